"""The window's choices of actuator and model between runs, and the film's history reset.

The *Bench, actuator and model* box offers them; `BenchChoice` carries them out: another
actuator file reopens the bench with it (on the virtual bench the physics changes too),
another model (the full one or the paper's published cubic) replaces the one the views
compare with, and *Model → Film relaxed* starts the creep history again. Each choice
redraws Fig. 3's model curves and says what it did in the messages.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from labrig.models import ConfigError, ModelError, load_actuator

from .bench_panel import BenchPanel, bench_text
from .drift_view import DriftView
from .messages import Messages
from .model_provider import ModelProvider
from .worker import LiveRunner, ReplayRunner, open_gui_bench, plain_error


class BenchChoice:
    """Actuator, model and film choices, and the bench box that shows them."""

    def __init__(
        self,
        live: LiveRunner | None,
        models: ModelProvider,
        drift: DriftView,
        panel: BenchPanel,
        messages: Messages,
        replay: Callable[[], ReplayRunner | None],
    ) -> None:
        self.live = live
        self.models = models
        self.drift = drift
        self.panel = panel
        self.messages = messages
        self._replay = replay  # the replay shown, if any
        panel.actuator_chosen.connect(self.choose_actuator)
        panel.model_chosen.connect(self.choose_model)

    def text(self) -> str:
        return bench_text(self.live, self._replay())

    def show(self) -> None:
        """The bench box, up to date."""
        source = self.live or self._replay()
        if source is None:  # a replay-only window, before its replay is shown
            return
        write_ahead = self.live.write_ahead_s if self.live else 0.0
        self.panel.show_bench(source.bench.config, self.text(), write_ahead)

    def film_relaxed(self) -> None:
        self.models.relax()
        self.messages.note(
            "film relaxed: the model's creep history starts again from the dashpot stretch "
            "ξ = λ1p (the pre-stretch)"
        )

    def choose_model(self, name: str) -> None:
        try:
            if not self.models.choose(name):
                return
        except (ModelError, ConfigError) as exc:
            self.messages.show_error(f"cannot use the {name} model: {exc}")
            return
        self.drift.set_relaxed(self.models.relaxed_curves())
        self.messages.note(
            f"model: {name}" + (" (no dashpot: no creep)" if name == "cubic" else "")
        )

    def choose_actuator(self, path: Path) -> None:
        live = self.live
        if live is None or live.busy or self._replay() is not None:
            self.messages.show_error("the actuator can be changed only on the bench, between runs")
            self.show()
            return
        old = live.bench.config
        if path == old.actuator_path:
            return
        try:
            params = load_actuator(path)
            config = replace(old, actuator=params, actuator_path=path)
            bench = open_gui_bench(config, speed=live.speed)
        except (ConfigError, ModelError, OSError) as exc:
            self.messages.show_error(f"cannot use the actuator {path.name}: {plain_error(exc)}")
            self.show()
            return
        live.replace_bench(bench)
        self.models.mount(bench, f"the actuator {path.name} was mounted")
        self.drift.clear_model()
        self.drift.set_relaxed(self.models.relaxed_curves())
        self.show()
        self.messages.note(f"actuator: {params.name} ({path})")
