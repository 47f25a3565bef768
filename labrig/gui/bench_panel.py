"""What the bench is: backend, actuator and model (both choosable), and every scaling.

The researcher at the bench sees which actuator file and which model the window compares
with, the amplifier's gain and monitor scalings, the laser's analog scaling, the sample
rate, block and write-ahead — the numbers every value on screen went through. The actuator
is chosen among the files beside the configured one (`configs/actuators/*.toml`), or any
file; the model among the full model and the paper's published Taylor cubic. Choosing is
possible only while no run is going.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QComboBox, QFormLayout, QGroupBox, QLabel, QVBoxLayout, QWidget

from labrig.bench.config import BenchConfig

from .worker import LiveRunner, ReplayRunner

#: The models the window can compare with: label → model name in `models`.
MODELS = {
    "full (two-branch Gent, dashpot)": "full",
    "cubic (the paper's published Taylor expansion)": "cubic",
}


def bench_text(live: LiveRunner | None, replay: ReplayRunner | None) -> str:
    """The bench in one line: the replayed file, the virtual bench and its pace, or the
    DAQ device and how it is reached."""
    if replay is not None:
        backend = replay.session.attrs.get("backend", "?")
        return f"replay of {replay.path.name} (recorded on {backend})"
    assert live is not None
    cfg = live.bench.config
    rate = f"{cfg.daq.sample_rate_Hz / 1e3:g} kS/s"
    if cfg.backend == "sim":
        speed = live.speed
        pace = (
            "as fast as it computes"
            if speed is None
            else "real time"
            if speed == 1
            else f"{speed:g}× real time"
        )
        return f"virtual bench (sim, {pace}) · {cfg.daq.device} · {rate}"
    where = f"over gRPC {cfg.grpc}" if cfg.grpc else "local NI-DAQmx"
    return f"{cfg.daq.device} ({where}) · {rate} · TREK {cfg.amplifier.spec.model}"


class BenchPanel(QWidget):
    actuator_chosen = Signal(Path)
    model_chosen = Signal(str)

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.bench_label = QLabel()
        self.actuator = QComboBox()
        self.actuator.setToolTip("the actuator on the bench: its parameters feed the model, "
                                 "the guard's field limit and, on the virtual bench, the physics")
        self.model = QComboBox()
        self.model.addItems(list(MODELS))
        self.model.setToolTip("the model the window compares the measurements with")
        self.actuator_label = QLabel()
        self.scalings = QLabel()
        for label in (self.bench_label, self.actuator_label, self.scalings):
            label.setWordWrap(True)
            label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        box = QGroupBox("Bench, actuator and model")
        form = QFormLayout(box)
        form.addRow("bench", self.bench_label)
        form.addRow("actuator", self.actuator)
        form.addRow("", self.actuator_label)
        form.addRow("model", self.model)
        form.addRow("scalings", self.scalings)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(box)
        self._paths: list[Path] = []
        self.actuator.currentIndexChanged.connect(self._actuator_changed)
        self.model.currentIndexChanged.connect(
            lambda i: self.model_chosen.emit(MODELS[self.model.itemText(i)])
        )

    def show_bench(self, config: BenchConfig, bench_text: str, write_ahead_s: float) -> None:
        self.bench_label.setText(bench_text)
        a = config.actuator
        self.actuator_label.setText(
            f"{a.name}: L1 {a.L1_m * 1e3:g} mm, L3 {a.L3_m * 1e3:g} mm, λ1p {a.lambda1_pre:g}, "
            f"λ2p {a.lambda2_pre:g}, spring {a.spring_stiffness_N_per_m:g} N/m, "
            f"τv {a.tau_v_s:g} s, m {a.actuator_mass_kg * 1e3:g} g ({config.actuator_path.name})"
        )
        amp, laser, daq = config.amplifier, config.laser, config.daq
        self.scalings.setText(
            f"amplifier TREK {amp.spec.model}: gain ×{amp.spec.gain_V_per_V:g} V/V; "
            f"HV monitor {amp.hv_monitor_V_per_V * 1e3:g} mV per V "
            f"({1 / amp.hv_monitor_V_per_V / 1e3:g} kV per V); current monitor "
            f"{amp.current_monitor_A_per_V * 1e3:g} mA per V · laser {laser.mm_per_V:g} mm/V, "
            f"offset {laser.offset_V:g} V · {daq.sample_rate_Hz / 1e3:g} kS/s, blocks of "
            f"{daq.block_size} ({daq.block_size / daq.sample_rate_Hz * 1e3:g} ms), output "
            f"written {write_ahead_s * 1e3:.0f} ms ahead"
        )
        self._list_actuators(config.actuator_path)

    def _list_actuators(self, current: Path) -> None:
        folder = current.parent
        paths = sorted(p for p in folder.glob("*.toml")) if folder.is_dir() else []
        if current not in paths:
            paths.insert(0, current)
        self._paths = paths
        self.actuator.blockSignals(True)
        self.actuator.clear()
        self.actuator.addItems([p.name for p in paths])
        self.actuator.setCurrentIndex(paths.index(current))
        self.actuator.blockSignals(False)

    def _actuator_changed(self, index: int) -> None:
        if 0 <= index < len(self._paths):
            self.actuator_chosen.emit(self._paths[index])

    def set_choosable(self, on: bool) -> None:
        self.actuator.setEnabled(on)
        self.model.setEnabled(on)

    def controls_by_label(self) -> dict[str, QWidget]:
        return {"actuator": self.actuator, "model": self.model}
