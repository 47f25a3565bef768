"""The acquisition loop's core: write drive blocks ahead, read blocks, scale, pair them.

AO sample k and AI sample k share one clock edge, so the command that produced a read block
is the block written that many samples earlier: a queue of commanded blocks pairs them.
`read()` does only that: read into a preallocated array, queue the next drive block through
the guard, scale to SI units. Analysis happens elsewhere.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from labrig.bench.instruments import Bench
from labrig.bench.safety import GuardViolation, MonitorMismatch
from labrig.drivers.daq import DaqFault, DaqStateError
from labrig.measure.drive import DriveGenerator
from labrig.session.codes import RawScale, quantize_volts


@dataclass(frozen=True)
class Block:
    """One read block with the HV that was commanded for the same samples."""

    start_index: int
    drive_V: np.ndarray
    hv_V: np.ndarray
    current_A: np.ndarray
    displacement_m: np.ndarray
    laser_valid: np.ndarray

    @property
    def stop_index(self) -> int:
        return self.start_index + len(self.drive_V)


class Acquisition:
    """Streams a `DriveGenerator` out and blocks in, on one bench (one owner thread)."""

    #: Blocks written ahead of the read position (besides the one being read) when the
    #: caller does not say: the sweeps' value, chosen from measurement
    #: (docs/decisions/0014-write-ahead.md). Read at construction, so a benchmark can try
    #: another value; a low-latency mode (tracking) passes its own.
    WRITE_AHEAD_BLOCKS = 5

    def __init__(
        self,
        bench: Bench,
        drive: DriveGenerator,
        write_ahead_blocks: int | None = None,
        read_timeout_s: float = 10.0,
    ) -> None:
        if write_ahead_blocks is None:
            write_ahead_blocks = self.WRITE_AHEAD_BLOCKS
        if write_ahead_blocks < 1:
            raise ValueError("write ahead at least one block")
        self.bench = bench
        self.drive = drive
        self.write_ahead_blocks = write_ahead_blocks
        self.read_timeout_s = read_timeout_s
        n_ai = len(bench.config.daq.ai)
        self._raw = np.empty((n_ai, bench.block_size))
        self._commanded: deque[np.ndarray] = deque()
        self.samples_read = 0
        self.running = False
        self.stream_failed = False  # a DAQ call of the stream raised: it cannot go on
        self.last_block: Block | None = None  # the newest block read
        #: refresh the hardware dead-man after every block (the doctor's trip test stops it)
        self.refresh_dead_man = True

    def _queue_block(self) -> None:
        """Generate, check and write the next drive block, all or nothing: a block the
        guard refuses leaves the generator where it was."""
        before = self.drive.snapshot()
        hv = self.drive.block(self.bench.block_size)
        step = self.bench.config.card.ao_lsb_V * self.bench.guard.gain
        np.multiply(np.rint(hv / step), step, out=hv)  # what the 16-bit DAC can output
        try:
            ao = self.bench.guard.command(hv)
        except GuardViolation:
            self.drive.restore(before)
            raise
        self._stream(self.bench.daq.write, ao[np.newaxis, :])
        self._commanded.append(hv)

    def _stream(self, call: Callable[..., object], *args: object) -> None:
        try:
            call(*args)
        except (DaqFault, DaqStateError):
            self.stream_failed = True
            raise

    def start(self) -> None:
        """Prefill and start a new stream (configuring the DAQ again after an earlier run)."""
        self._stream(self.bench.ready_for_stream)
        for _ in range(self.write_ahead_blocks + 1):
            self._queue_block()
        self._stream(self.bench.daq.start)
        self.running = True

    def read(self) -> Block:
        """The next block (waits for it), after queueing one more drive block."""
        self._stream(self.bench.daq.read, self._raw, self.read_timeout_s)
        if self.refresh_dead_man:  # the loop itself, once per block: a hung loop stops it
            self._stream(self.bench.daq.feed_watchdog)
        self._queue_block()
        scaled = self.bench.scale(quantize_volts(self._raw, self.bench.config.card.ai_lsb_V))
        start = self.samples_read
        self.samples_read += self.bench.block_size
        self.last_block = Block(
            start,
            self._commanded.popleft(),
            scaled.hv_V,  # Bench.scale returns new arrays: nothing to copy
            scaled.current_A,
            scaled.displacement_m,
            scaled.laser_valid,
        )
        return self.last_block

    @property
    def latency_blocks(self) -> int:
        """Blocks between a drive change and the first read block that contains it."""
        return len(self._commanded)

    def ramp_to_zero(self, on_block: Callable[[Block], None] | None = None) -> int:
        """Ramp the drive to 0 V (AC first, then DC: the peak falls at the ramp rate) and
        keep streaming until the ramp's last queued sample has been generated, so that
        stopping afterwards does not cut the ramp (the card would hold the level it had
        reached, and the 0 V write would then be a step).

        The current is watched all the way down: an overcurrent raises `MonitorMismatch`
        at once, so the caller drops the output instead of ramping into a breakdown.
        Returns the ramp's length in samples.
        """
        ramp_samples = self.drive.zero()
        step_V = self.bench.config.limits.dc_ramp_V_per_s * self.bench.block_size
        step_V /= self.bench.sample_rate_Hz
        level = self.drive.dc_V + self.drive.ac_V
        blocks = 2 + int(level / step_V)
        for i in range(blocks + self.latency_blocks):
            if i < blocks and self.drive.settled:
                continue
            block = self.read()
            if on_block is not None:
                on_block(block)
            try:
                self.bench.config.monitor_check.check(block.drive_V, block.hv_V, block.current_A)
            except MonitorMismatch as exc:
                if exc.overcurrent:
                    raise
        return ramp_samples

    def stop(self) -> None:
        """0 V and stop (the bench stays open)."""
        self.running = False
        self.bench.safe_state()


def raw_scales(bench: Bench) -> dict[str, RawScale]:
    """The code step of each recorded channel, in its unit: the AI channels at the ADC's
    step through their scaling, the drive (the HV command) at the DAC's step × the gain."""
    config = bench.config
    lsb = config.card.ai_lsb_V
    amp, laser = config.amplifier, config.laser
    return {
        "drive_V": RawScale(config.card.ao_lsb_V * bench.guard.gain),
        "hv_monitor_V": RawScale(lsb / amp.hv_monitor_V_per_V),
        "current_monitor_A": RawScale(lsb * amp.current_monitor_A_per_V),
        "displacement_m": RawScale(lsb * laser.m_per_V, -laser.offset_V * laser.m_per_V),
    }
