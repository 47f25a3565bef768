"""Reading and writing the virtual card's buffers, as DAQmx Read and Write do.

Reads start a task that is not running and stop it after, wait up to their timeout (and
return −200284 with what they have), follow DAQmx's READ_ALL_AVAILABLE rules and the read
position properties, and drain reads longer than the buffer as samples come. Writes refuse
AO values outside the channel's limits, NaN and infinity (−200561) before anything changes,
change the pins at once on demand, and fill (and, before start, grow) the output buffer.
Mixed into `VirtualDevice`.
"""

from __future__ import annotations

import math
import time

import numpy as np
from nidaqmx.constants import (
    ReadRelativeTo,
    RegenerationMode,
    WriteRelativeTo,
)

from labrig.drivers.sim.daqmx.errors import DaqmxError, E, bad_value
from labrig.drivers.sim.daqmx.signals import (
    is_wired,
)
from labrig.drivers.sim.daqmx.tasks import State, VirtualTask, ring_get, ring_put

READ_ALL_AVAILABLE = -1
ALLOW_REGEN = RegenerationMode.ALLOW_REGENERATION.value
REL = ReadRelativeTo


class Streams:
    """DAQmx Read and Write on `VirtualDevice` (a mixin: it works on the device)."""

    def read(
        self, task_name: str, n: int, timeout_s: float, kind: str = "ai"
    ) -> tuple[np.ndarray, int, int]:
        """Read n samples per channel (or all available with -1), waiting up to timeout.

        Returns (block (n_ch, m), m, status): status is 0 or -200284 (timeout: the samples
        read so far are returned). A task that is not running is started for the read and
        stopped after it, as DAQmx does.
        """
        with self.lock:
            self._check_present()
            task = self.task(task_name)
            if task.kind != kind or not task.is_input:
                # NI's codes: no channels; no input channels; input of another type
                raise DaqmxError(
                    E.CAN_NOT_PERFORM_OP_WHEN_NO_CHANS_IN_TASK
                    if not task.channels
                    else E.READ_NO_INPUT_CHANS_IN_TASK
                    if not task.is_input
                    else E.READ_CHAN_TYPE_MISMATCH,
                    f"The task holds {task.kind.upper() or 'no'} channels; this read is for "
                    f"{kind.upper()}",
                    task=task.name,
                    samps_per_chan_read=0,
                )
            implicit = not task.running
            if implicit:
                if not task.read_props.get("auto_start", True):
                    raise DaqmxError(
                        E.CANNOT_READ_WHEN_AUTO_START_FALSE_AND_TASK_NOT_RUNNING_OR_COMMITTED,
                        task=task.name,
                        samps_per_chan_read=0,
                    )
                self.start(task_name)
        try:
            if not task.hw_timed:
                return self._read_on_demand(task, n)
            return self._read_buffered(task, n, timeout_s)
        finally:
            if implicit:
                with self.lock:
                    if task_name in self._tasks and task.running:
                        self._stop(task, max(task.explicit_state, State.VERIFIED))

    def _read_on_demand(self, task: VirtualTask, n: int) -> tuple[np.ndarray, int, int]:
        with self.lock:
            m = 1 if n == READ_ALL_AVAILABLE else n
            samples = task.on_demand_samples + np.arange(m)
            task.on_demand_samples += m
            if task.kind == "di":
                return self._convert_di(task, samples), m, 0
            on_demand = getattr(self.source, "on_demand", None)
            if callable(on_demand) and any(is_wired(self.source, c.pin) for c in task.analog):
                on_demand()
            ao_V = np.repeat(self.ao_pin_V[:, None], m, axis=1)
            return self._convert_ai(task, ao_V, samples), m, 0

    def read_start(self, task: VirtualTask) -> int:
        """Sample number the next read starts at (DAQmx's RelativeTo and Offset)."""
        rel = task.read_props.get("relative_to", REL.CURRENT_READ_POSITION.value)
        offset = int(task.read_props.get("offset", 0))
        if rel == REL.FIRST_SAMPLE.value:
            base = task.first_sample
        elif rel == REL.MOST_RECENT_SAMPLE.value:
            base = task.acquired
        elif rel in (REL.REFERENCE_TRIGGER.value, REL.FIRST_PRETRIGGER_SAMPLE.value):
            if task.ref_trigger_at is None:
                base = task.first_sample
            else:
                base = task.ref_trigger_at - (
                    task.ref_trigger.pretrig_samples
                    if rel == REL.FIRST_PRETRIGGER_SAMPLE.value
                    else 0
                )
        else:
            base = task.read_pos
        return base + offset

    def samples_to_read(self, task: VirtualTask) -> int:
        """DAQmx_Read_DefaultNumberOfSamplesToRead: what READ_ALL_AVAILABLE means now."""
        if not task.hw_timed:
            return 1
        if self._awaits_the_record(task):  # nothing readable yet; then the whole record
            return 0 if task.read_props.get("read_all_avail_samp") else task.timing.samps_per_chan
        start = self.read_start(task) if task.running else task.first_sample
        if task.finite and not task.read_props.get("read_all_avail_samp", False):
            if not task.running:
                return task.timing.samps_per_chan
            end = task.end_sample
            if not math.isfinite(end):  # the record's trigger has not come: the whole record
                # (NI-DAQmx waits for the task to acquire all its samples; a start trigger's
                # record is the next samps_per_chan after those acquired, as _fire sets it)
                end = (
                    (task.ref_trigger_at or 0) + task.timing.samps_per_chan
                    if task.ref_trigger.enabled
                    else task.acquired + task.timing.samps_per_chan
                )
            return int(max(0, end - start))
        return max(0, task.acquired - start) if task.running else 0

    def _read_buffered(
        self, task: VirtualTask, n: int, timeout_s: float
    ) -> tuple[np.ndarray, int, int]:
        """Wait for and copy out `n` samples; a read longer than the buffer drains it as the
        samples come, as DAQmx does."""
        deadline = math.inf if timeout_s < 0 else time.monotonic() + timeout_s
        sleep_s = float(task.read_props.get("sleep_time", 0.001))
        parts: list[np.ndarray] = []
        got = 0
        pos = want = -1
        while True:
            with self.lock:
                self._check_present()
                if task.name not in self._tasks:
                    raise DaqmxError(
                        E.INVALID_TASK, f"Task Name: {task.name}", samps_per_chan_read=got
                    )
                self.advance()
                if task.error is not None:
                    raise DaqmxError(task.error.code, task=task.name, samps_per_chan_read=got)
                if want < 0 and self._awaits_the_record(task):
                    # (the sleep below is outside the lock: the trigger may come from
                    # another client call, a DO or AO write, while this read waits)
                    now = time.monotonic()
                    if n == 0 or (
                        n == READ_ALL_AVAILABLE and task.read_props.get("read_all_avail_samp")
                    ):
                        return self._joined(task, parts), 0, 0  # nothing is readable yet
                    if now >= deadline:
                        return self._joined(task, parts), 0, E.SAMPLES_NOT_YET_AVAILABLE
                    remaining_s = 0.01
                else:
                    if want < 0:
                        pos = self.read_start(task)
                        want = self.samples_to_read(task) if n == READ_ALL_AVAILABLE else n
                    if task.finite and not task.start_trigger.retriggerable:
                        if math.isfinite(task.end_sample):
                            want = int(min(want, got + max(0, task.end_sample - pos)))
                        if want == 0 and n not in (0, READ_ALL_AVAILABLE):
                            raise DaqmxError(
                                E.SAMPLES_WILL_NEVER_BE_AVAILABLE,
                                "Attempted to read a sample beyond the final sample acquired.",
                                task=task.name,
                                samps_per_chan_read=0,
                            )
                    assert task.buf is not None
                    if pos < task.acquired - task.buf.shape[1] or pos < 0:
                        raise DaqmxError(
                            E.SAMPLES_NO_LONGER_AVAILABLE, task=task.name, samps_per_chan_read=got
                        )
                    k = int(min(want - got, max(0, task.acquired - pos)))
                    if k > 0:
                        parts.append(self._take(task, pos, k))
                        pos += k
                        got += k
                    if got >= want:
                        return self._joined(task, parts), got, 0
                    now = time.monotonic()
                    if now >= deadline:
                        return self._joined(task, parts), got, E.SAMPLES_NOT_YET_AVAILABLE
                    remaining_s = (want - got) / task.timing.rate_Hz
                    if task.armed or (task.ref_trigger.enabled and task.ref_trigger_at is None):
                        remaining_s = 0.01
            time.sleep(max(1e-4, min(remaining_s, deadline - now, 0.05, max(sleep_s, 1e-4) * 50)))

    def _awaits_the_record(self, task: VirtualTask) -> bool:
        """A read of a reference-triggered record waits until the record is complete.

        NI-DAQmx reads such a record from its first pretrigger sample (the default
        RelativeTo with a reference trigger), and the read can begin only once the
        acquisition has ended (NI-DAQmx Help, "Controlling Where in the Buffer to Read");
        before the trigger the pretrigger samples are a ring the card keeps overwriting.
        Reads relative to the first or the most recent sample are the caller's explicit
        choice and are served as the samples come ("to read samples at once even with a
        reference trigger, set RelativeTo to First Sample")."""
        if not (task.ref_trigger.enabled and task.running):
            return False
        if task.ref_trigger_at is not None and task.acquired >= task.end_sample:
            return False
        rel = task.read_props.get("relative_to", REL.CURRENT_READ_POSITION.value)
        return rel not in (REL.FIRST_SAMPLE.value, REL.MOST_RECENT_SAMPLE.value)

    def _joined(self, task: VirtualTask, parts: list[np.ndarray]) -> np.ndarray:
        if len(parts) == 1:
            return parts[0]
        if not parts:
            assert task.buf is not None
            return np.empty((len(task.channels), 0), dtype=task.buf.dtype)
        return np.concatenate(parts, axis=1)

    def _take(self, task: VirtualTask, start: int, m: int) -> np.ndarray:
        """Samples start..start+m (m > 0) of the buffer; the read position moves past them."""
        assert task.buf is not None
        data = ring_get(task.buf, start, m)
        task.read_pos = start + m
        return data

    def write(self, task_name: str, block: np.ndarray, auto_start: bool, timeout_s: float) -> int:
        """Write block (n_ch, n); blocks (up to timeout) while the buffer is full.

        AO values outside a channel's min..max, and NaN or infinity, are refused with DAQmx's
        -200561 before anything reaches a pin or the buffer.
        """
        deadline = math.inf if timeout_s < 0 else time.monotonic() + timeout_s
        with self.lock:
            self._check_present()
            task = self.task(task_name)
            n_ch = len(task.channels)
            if task.is_input or not n_ch:
                raise DaqmxError(
                    E.WRITE_NO_OUTPUT_CHANS_IN_TASK
                    if n_ch
                    else E.CAN_NOT_PERFORM_OP_WHEN_NO_CHANS_IN_TASK,
                    "Writes need an output task.",
                    task=task.name,
                    samps_per_chan_written=0,
                )
            if block.ndim != 2 or block.shape[0] != n_ch:
                raise DaqmxError(
                    E.WRITE_NUM_CHANS_MISMATCH,
                    f"Number of Channels in Task: {n_ch}\n\nNumber of Channels in Data: "
                    f"{block.shape[0] if block.ndim == 2 else 1}",
                    task=task.name,
                    samps_per_chan_written=0,
                )
            n = block.shape[1]
            if task.kind == "ao":
                self._check_ao_values(task, block)
            if task.kind == "do":
                self.check_not_locked(task)
            if not task.hw_timed:  # on demand: the pins change now
                if n == 0:
                    return 0
                if not task.running and not auto_start:
                    raise DaqmxError(
                        E.CANNOT_WRITE_WHEN_AUTO_START_FALSE_AND_TASK_NOT_RUNNING,
                        task=task.name,
                        samps_per_chan_written=0,
                    )
                implicit = not task.running
                if implicit:
                    self.start(task_name)
                self._apply_output(task, block[:, -1])
                if implicit:
                    self._stop(task, max(task.explicit_state, State.VERIFIED))
                return n
            self.advance()
            task.check()
            if task.buf is None:
                size = (
                    task.output_buffer
                    if task.output_buffer is not None
                    else max(n, task.timing.samps_per_chan)
                )
                task.buf = np.zeros((n_ch, max(1, size)), dtype=block.dtype)
            start = self._write_start(task)
            if not task.running and task.output_buffer is None:
                need = max(task.written, start) + n
                if need > task.buf.shape[1]:  # before start, an unset buffer grows
                    grown = np.zeros((n_ch, need), dtype=task.buf.dtype)
                    grown[:, : task.written] = task.buf[:, : task.written]
                    task.buf = grown
            if start != task.written:  # WriteRelativeTo / Offset, before the generation
                if start + n > task.buf.shape[1]:
                    raise bad_value(
                        "DAQmx_Write_Offset",
                        start,
                        f"the write ends beyond the buffer ({task.buf.shape[1]} samples)",
                        task.name,
                    )
                task.buf[:, start : start + n] = block
                task.written = max(task.written, start + n)
                return n
        done = 0
        while True:
            with self.lock:
                self._check_present()
                task = self.task(task_name)
                self.advance()
                task.check()
                assert task.buf is not None
                cap = task.buf.shape[1]
                regen = task.write_props.get("regen_mode", ALLOW_REGEN) == ALLOW_REGEN
                limit = task.regen_len if (regen and task.running) else cap
                space = limit - (task.written - task.generated)
                k = min(space, n - done)
                if k > 0:
                    ring_put(task.buf, task.written, block[:, done : done + k], limit or cap)
                    task.written += k
                    done += k
                if done == n:
                    if auto_start and not task.running:
                        self.start(task_name)
                    return n
                now = time.monotonic()
                if not task.running or now >= deadline:
                    raise DaqmxError(
                        E.SAMPLES_CAN_NOT_YET_BE_WRITTEN,
                        task=task.name,
                        samps_per_chan_written=done,
                    )
                wait_s = (n - done) / task.timing.rate_Hz
            time.sleep(max(1e-4, min(wait_s, deadline - now, 0.05)))

    def _write_start(self, task: VirtualTask) -> int:
        """Buffer position of the next write (DAQmx's Write RelativeTo and Offset)."""
        rel = task.write_props.get("relative_to", WriteRelativeTo.CURRENT_WRITE_POSITION.value)
        offset = int(task.write_props.get("offset", 0))
        base = 0 if rel == WriteRelativeTo.FIRST_SAMPLE.value else task.written
        start = base + offset
        if start == task.written:
            return start
        if task.running:
            raise bad_value(
                "DAQmx_Write_RelativeTo",
                rel,
                "while a generation runs the virtual card writes at the current position only",
                task.name,
            )
        if start < 0:
            raise DaqmxError(
                E.NEGATIVE_WRITE_SAMPLE_NUMBER, task=task.name, samps_per_chan_written=0
            )
        return start

    def _check_ao_values(self, task: VirtualTask, block: np.ndarray) -> None:
        for row, ch in enumerate(task.analog):
            values = block[row]
            finite = np.isfinite(values)
            tol = 1e-9 * max(1.0, ch.range_V)
            bad = (
                ~finite | (values < ch.requested_min_V - tol) | (values > ch.requested_max_V + tol)
            )
            if bad.any():
                i = int(np.argmax(bad))
                raise DaqmxError(
                    E.INVALID_AO_DATA_WRITE,
                    f"Channel Name: {ch.name}\n\nValue Requested: {values[i]!r} (sample {i})\n\n"
                    f"Minimum Value: {ch.requested_min_V:g}\n\nMaximum Value: "
                    f"{ch.requested_max_V:g}\n\nNothing was written.",
                    task=task.name,
                    samps_per_chan_written=0,
                )
