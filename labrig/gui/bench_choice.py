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

from labrig.models import ActuatorParams, ConfigError, ModelError, load_actuator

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
        first = live.bench.config if live is not None else None
        #: the configured plant film ([sim] actuator, or None: the actuator's): another
        #: actuator file chosen in the box brings its own physics back with it
        self._plant = (first.plant_actuator, first.plant_actuator_path) if first else (None, None)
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
        if path == live.bench.config.actuator_path:
            return
        plant, plant_path = self._plant
        self._mount(path, f"the actuator {path.name} was mounted", plant, plant_path)

    def use_fitted(self, path: Path) -> bool:
        """A fitted actuator file as the bench's actuator and model, from the next run on.
        The virtual plant keeps the film it simulates (a fit changes what the bench
        believes, not the physics); False, with the reason shown, when it cannot."""
        live = self.live
        if live is None or live.busy or self._replay() is not None:
            self.messages.show_error("the fitted film can be used only on the bench, between runs")
            return False
        old = live.bench.config
        if old.plant is None:  # a real bench: no plant to keep
            return self._mount(path, f"the fitted film {path.name} is used", None, None)
        plant_path = old.plant_actuator_path or old.actuator_path
        return self._mount(path, f"the fitted film {path.name} is used", old.plant_film, plant_path)

    def _mount(
        self, path: Path, why: str, plant: ActuatorParams | None, plant_path: Path | None
    ) -> bool:
        live = self.live
        assert live is not None
        old = live.bench.config
        try:
            params = load_actuator(path)
            config = replace(
                old, actuator=params, actuator_path=path, plant_actuator=plant,
                plant_actuator_path=plant_path,
            )
            bench = open_gui_bench(config, speed=live.speed)
        except (ConfigError, ModelError, OSError) as exc:
            self.messages.show_error(f"cannot use the actuator {path.name}: {plain_error(exc)}")
            self.show()
            return False
        live.replace_bench(bench)
        self.models.mount(bench, why)
        self.drift.clear_model()
        self.drift.set_relaxed(self.models.relaxed_curves())
        self.show()
        self.messages.note(f"actuator: {params.name} ({path})")
        return True
