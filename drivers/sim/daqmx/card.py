"""The PXIe-6361 as a data sheet: channels, ranges, rates, timebase and terminal names.

Card facts (docs/virtual-device.md §Card, after NI's X Series specifications): 16 AI
(8 differential pairs ai0/ai8 … ai7/ai15), 16 bit, ranges ±10/5/2/1/0.5/0.2/0.1 V,
2 MS/s single channel and 1 MS/s aggregate over scanned channels; 2 AO at ±10/±5 V, 16 bit,
2.86 MS/s with one channel and 2 MS/s per channel with two; 24 DIO lines in three 8-line
ports (port0 is hardware-timed, port1 and port2 are the static PFI0..15 lines); 4 counters;
one analog trigger input APFI0; a 100 MHz timebase divided down to every sample clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from labrig.drivers.cards import PXIE_6361, VIRTUAL_CARD_SERIAL
from labrig.drivers.sim.daqmx.errors import DaqmxError, E

#: The facts the bench configuration checks against (drivers/cards.py) are taken from
#: there, so that the virtual card and the configuration check cannot disagree.
_CARD = PXIE_6361


@dataclass(frozen=True)
class CardSpec:
    """Capabilities of the simulated card (PXIe-6361 unless told otherwise)."""

    product_type: str = _CARD.product_type
    product_num: int = 0x7429  # NI's product number of the PXIe-6361
    serial_number: int = VIRTUAL_CARD_SERIAL  # labrig's virtual card: its identity
    n_ai: int = _CARD.ai_single_ended
    n_ao: int = _CARD.ao_channels
    dio_port_lines: tuple[int, ...] = (8, 8, 8)
    n_counters: int = 4
    n_apfi: int = 1
    ai_ranges_V: tuple[float, ...] = (_CARD.ai_max_V, 5.0, 2.0, 1.0, 0.5, 0.2, 0.1)
    ao_ranges_V: tuple[float, ...] = (_CARD.ao_max_V, 5.0)
    ai_resolution_bits: int = _CARD.ai_resolution_bits
    ao_resolution_bits: int = _CARD.ao_resolution_bits
    ai_max_single_rate_Hz: float = _CARD.ai_max_single_rate_Hz
    ai_max_aggregate_rate_Hz: float = _CARD.ai_max_aggregate_rate_Hz
    ao_max_rate_1ch_Hz: float = _CARD.ao_max_rate_1ch_Hz
    ao_max_rate_per_ch_Hz: float = 2.0e6
    do_max_rate_Hz: float = 10.0e6
    timebase_Hz: float = 100e6
    #: calibration facts a client may read (X Series: self-calibration, 2-year interval)
    ext_cal_recommended_interval_months: int = 24
    cal_date: tuple[int, int, int, int, int] = (2024, 3, 1, 10, 0)

    @property
    def min_rate_Hz(self) -> float:
        """Slowest sample clock: the 100 kHz timebase divided by 2**32."""
        return 100e3 / 2**32

    def ai_max_rate_Hz(self, n_channels: int) -> float:
        if n_channels <= 1:
            return self.ai_max_single_rate_Hz
        return self.ai_max_aggregate_rate_Hz / n_channels

    def ao_max_rate_Hz(self, n_channels: int) -> float:
        return self.ao_max_rate_1ch_Hz if n_channels <= 1 else self.ao_max_rate_per_ch_Hz

    def coerce_rate(self, rate_Hz: float) -> tuple[float, int]:
        """The sample clock the card makes for `rate_Hz`: timebase / divisor, and the divisor.

        DAQmx divides the sample clock timebase by an integer and coerces the rate up to the
        next rate it can make (docs/virtual-device.md §Timing).
        """
        timebase = self.timebase_Hz if rate_Hz >= self.timebase_Hz / 2**32 else 100e3
        divisor = max(1, math.floor(timebase / rate_Hz * (1 + 1e-12)))
        return timebase / divisor, divisor

    def ai_range_for(self, lo: float, hi: float) -> float | None:
        """The smallest ±range holding lo..hi (DAQmx widens min/max to it), or None."""
        return _smallest(self.ai_ranges_V, lo, hi)

    def ao_range_for(self, lo: float, hi: float) -> float | None:
        return _smallest(self.ao_ranges_V, lo, hi)


def _smallest(ranges: tuple[float, ...], lo: float, hi: float) -> float | None:
    for r in sorted(ranges):
        if -r * (1 + 1e-9) <= lo and hi <= r * (1 + 1e-9):
            return r
    return None


class Terminals:
    """The card's terminal names: `/<dev>/PFI0`, `/<dev>/ai/SampleClock`, …

    DAQmx accepts a terminal with or without the device prefix ("PFI0", "/Dev1/PFI0") and
    reports it fully qualified; `qualify` does that and refuses names the card lacks.
    """

    SIGNALS = (
        "ai/SampleClock",
        "ai/SampleClockTimebase",
        "ai/StartTrigger",
        "ai/ReferenceTrigger",
        "ai/PauseTrigger",
        "ai/ConvertClock",
        "ai/ConvertClockTimebase",
        "ao/SampleClock",
        "ao/SampleClockTimebase",
        "ao/StartTrigger",
        "ao/PauseTrigger",
        "di/SampleClock",
        "di/SampleClockTimebase",
        "di/StartTrigger",
        "di/ReferenceTrigger",
        "di/PauseTrigger",
        "do/SampleClock",
        "do/SampleClockTimebase",
        "do/StartTrigger",
        "do/PauseTrigger",
        "100MHzTimebase",
        "20MHzTimebase",
        "100kHzTimebase",
        "10MHzRefClock",
        "ChangeDetectionEvent",
        "AnalogComparisonEvent",
        "PXI_Clk10",
        "PXIe_Clk100",
        "PXI_Star",
        "PXIe_DStarA",
        "PXIe_DStarB",
        "PXIe_DStarC",
        "PXIe_DStarD",
        "PXIe_DStarE",
        "PXIe_DStarF",
        "PXIe_DStarG",
        "PXIe_DStarH",
        "PXIe_DStarI",
        "PXIe_DStarJ",
        "PXIe_DStarK",
        "PXIe_DStarL",
        "PXIe_DStarM",
        "PXIe_DStarN",
        "PXIe_DStarO",
        "PXIe_DStarP",
        "PXIe_DStarQ",
        "PXIe_DStarR",
        "PXIe_DStarS",
        "PXIe_DStarT",
        "PXIe_DStarU",
        "PXIe_DStarV",
        "PXIe_DStarW",
        "PXIe_DStarX",
        "PXIe_DStarY",
        "PXIe_DStarZ",
        "FrequencyOutput",
        "WatchdogExpiredEvent",
        "SyncPulseEvent",
        "WatchdogExpirationTrigger",
    )

    def __init__(self, device: str, spec: CardSpec) -> None:
        self.device = device
        names = list(self.SIGNALS)
        names += [f"PFI{i}" for i in range(sum(spec.dio_port_lines[1:]))]
        names += [f"PXI_Trig{i}" for i in range(8)]
        names += [f"APFI{i}" for i in range(spec.n_apfi)]
        for c in range(spec.n_counters):
            names += [
                f"Ctr{c}{s}" for s in ("Source", "Gate", "Aux", "A", "B", "Z", "InternalOutput")
            ]
            names.append(f"Ctr{c}ArmStartTrigger")
        self.local = names
        self._by_lower = {n.lower(): n for n in names}

    @property
    def all(self) -> list[str]:
        return [f"/{self.device}/{n}" for n in self.local]

    def qualify(self, term: str, task: str = "") -> str:
        """'PFI0' or '/Dev/PFI0' → '/Dev/PFI0'; -89120 for a terminal the card lacks."""
        local = self.local_name(term, task)
        return f"/{self.device}/{local}"

    def local_name(self, term: str, task: str = "") -> str:
        text = term.strip()
        parts = [p for p in text.split("/") if p]
        if len(parts) >= 2 and parts[0].lower() == self.device.lower():
            parts = parts[1:]
        elif text.startswith("/") and len(parts) >= 2:
            raise DaqmxError(
                E.INVALID_ROUTING_SOURCE_TERMINAL_NAME_ROUTING,
                f"Property: source terminal\n\nSource Terminal: {term}\n\nDevice: {self.device} "
                f"(the only device on this server)",
                task=task,
            )
        found = self._by_lower.get("/".join(parts).lower())
        if found is None:
            raise DaqmxError(
                E.INVALID_ROUTING_SOURCE_TERMINAL_NAME_ROUTING,
                f"Source Terminal: {term}\n\nDevice: {self.device}",
                task=task,
            )
        return found


__all__ = ["CardSpec", "Terminals"]
