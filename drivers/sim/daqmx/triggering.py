"""Triggers of the virtual card: when a task's clock starts, and where a record is cut.

Digital edges are time-stamped changes of PFI lines (a DO task on port1/port2 makes them),
so a start trigger fires at the edge's own time however late the next call comes. Analog
edge and window triggers convert the trigger channel while the task waits and fire at the
first sample that meets the condition (with hysteresis). A reference trigger is looked for
in each new block once the pretrigger samples are in. Mixed into `VirtualDevice`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from labrig.drivers.sim.daqmx.errors import E
from labrig.drivers.sim.daqmx.tasks import VirtualTask, ring_put
from labrig.drivers.sim.daqmx.timing import (
    ENTERING_WINDOW,
    FALLING,
    SLOPE_RISING,
    TRIG_ANLG_EDGE,
    TRIG_ANLG_WIN,
    TRIG_DIG_EDGE,
)


class Triggering:
    """Start and reference triggers of `VirtualDevice` (a mixin: it works on the device)."""

    def trigger_source_channel(self, task: VirtualTask, src: str) -> int | None:
        """Row of the task channel an analog trigger source names, or None (APFI)."""
        key = src.strip().strip("/").lower()
        for row, ch in enumerate(task.analog):
            phys = ch.physical.lower()
            if key in (ch.name.lower(), phys, phys.split("/", 1)[1]):
                return row
        return None

    def _try_fire_start(self, task: VirtualTask, now: float) -> None:
        """Fire an armed task's start trigger if it has occurred by `now` (t0 is set)."""
        trig = task.start_trigger
        since = task.t_start
        if self.externally_clocked(task):
            t_edge = self.counter_clock_edge(task, now)
            if t_edge is not None:  # clocked by a counter output that is generating
                self._fire(task, t_edge)
            return  # else no clock edge ever comes
        if not trig.enabled:
            if task.is_input or not self._follows_ai(task):
                self._fire(task, since)
            return
        if trig.trig_type == TRIG_DIG_EDGE:
            # (an output on /<dev>/ai/StartTrigger finds no edge here: the AI task's start
            # starts it, _ai_clock_started)
            t = self._pfi_edge_after(self._start_source(task), trig.dig_edge, since, now)
            if t is not None:
                self._fire(task, t)
        # analog triggers are found in the converted samples (_advance_input)

    def _fire(self, task: VirtualTask, t: float) -> None:
        """The start trigger at time t: the next sample (input) or the first (output) is
        at t. An input re-armed by a retrigger goes on counting its samples."""
        task.armed = False
        if task.is_input:
            task.t0 = t - task.acquired / task.timing.rate_Hz
            if task.finite and not task.ref_trigger.enabled:
                task.end_sample = task.acquired + task.timing.samps_per_chan
            if task.kind == "ai":
                self._ai_clock_started(task, t)
        else:  # an output is armed only by its start: nothing is generated yet
            task.t0 = t

    def _pfi_edge_after(self, src: str, edge: int, since: float, now: float) -> float | None:
        local = src.strip("/").split("/", 1)[-1].lower()
        if local == "watchdogexpiredevent":
            return self.watchdog_event_after(since, now) if edge != FALLING else None
        if not local.startswith("pfi"):
            return None  # nothing drives the other terminals of the virtual card
        pfi = int(local[3:])
        for t, line, level in self.pfi_edges:
            if line == pfi and since <= t <= now and level == (0 if edge == FALLING else 1):
                return t
        return None

    def _watch_analog_start(self, task: VirtualTask, now: float) -> None:
        """Convert the trigger channel while armed; fire at the first level crossing.

        Every clock edge is converted once: the samples of a watched block after the end
        of the record its crossing started are kept (`ahead`) and are the first the
        detector sees once a retriggerable task re-arms there, not converted again."""
        rate = task.timing.rate_Hz
        state = task.trig_state
        done = state.setdefault("watched", 0)  # edges converted while armed
        target = int((now - task.t_start) * rate + 1e-9)
        trig = task.start_trigger
        row = self.trigger_source_channel(
            task, trig.anlg_src if trig.trig_type == TRIG_ANLG_EDGE else trig.win_src
        )
        # Outputs waiting for this task's clock or start trigger generate from the crossing's
        # edge on, and the AI conversions after it see what they generate (_drive_followers,
        # edge by edge with the acquisition): while such an output waits, the trigger channel
        # is converted one edge at a time, so no edge after the crossing is converted here.
        chunk = 1 if self._outputs_waiting_for(task) else self._max_chunk
        while done < target:
            # (the edges after a record, converted with it, were due by the same `now`)
            y = state.pop("ahead", None)
            if y is None:
                n = min(target - done, chunk)
                ao_V = np.repeat(self.ao_pin_V[:, None], n, axis=1)
                try:
                    y = self._convert_ai(task, ao_V, task.acquired + np.arange(n))
                except Exception as exc:
                    task.fail(E.DEV_CANNOT_BE_ACCESSED, f"The virtual bench failed: {exc}")
                    self._done(task)
                    return
            n = y.shape[1]
            signal = y[row] if row is not None else np.zeros(n)  # APFI0: nothing wired
            k = self._crossing(trig, signal, state)
            if k is not None:
                state["watched"] = 0
                self._fire(task, task.t_start + (done + k) / rate)
                first = task.acquired
                stored = self._store_block(task, y[:, k:])
                if task.kind == "ai":  # the outputs it started generate from the crossing on
                    held = np.repeat(self.ao_pin_V[:, None], stored, axis=1)
                    self._drive_followers(task, first, stored, held)
                if k + stored < n:  # the record ended inside the block: keep the rest
                    state["ahead"] = y[:, k + stored :]
                return
            done += n
            state["watched"] = done

    def _outputs_waiting_for(self, task: VirtualTask) -> bool:
        """An AO or DO task armed on this AI task's sample clock or start trigger."""
        if task.kind != "ai":
            return False
        return any(
            out.running and out.armed and not out.is_input and self._follows_ai(out)
            for out in self._tasks.values()
        )

    def _store_block(self, task: VirtualTask, y: np.ndarray) -> int:
        """Store what of a block the record and the buffer take; return how many samples."""
        assert task.buf is not None
        n = int(min(y.shape[1], task.end_sample - task.acquired, self._room(task)))
        if n <= 0:
            return 0
        ring_put(task.buf, task.acquired, y[:, :n])
        task.acquired += n
        return n

    def _crossing(self, trig: Any, y: np.ndarray, state: dict[str, Any]) -> int | None:
        """First sample that meets an analog edge or window condition (with hysteresis)."""
        if trig.trig_type == TRIG_ANLG_WIN:
            inside = (y >= trig.win_btm_V) & (y <= trig.win_top_V)
            want = trig.win_when == ENTERING_WINDOW
            prev = state.get("inside", not want)
            seq = np.concatenate(([prev], inside))
            hit = np.nonzero((seq[1:] == want) & (seq[:-1] != want))[0]
            if hit.size:  # the detector stops at the trigger, in the trigger's state
                state["inside"] = want
                return int(hit[0])
            state["inside"] = bool(inside[-1]) if inside.size else prev
            return None
        level, hyst = trig.anlg_level_V, max(trig.anlg_hyst_V, 0.0)
        rising = trig.anlg_slope == SLOPE_RISING
        armed = state.get("armed", False)
        for i, v in enumerate(y):  # short loops: only while waiting for a trigger
            if rising:
                if armed and v >= level:
                    state["armed"] = False
                    return i
                if v < level - hyst:
                    armed = True
            else:
                if armed and v <= level:
                    state["armed"] = False
                    return i
                if v > level + hyst:
                    armed = True
        state["armed"] = armed
        return None

    def _find_ref_trigger(self, task: VirtualTask, y: np.ndarray, start: int) -> int | None:
        """Sample number of the reference trigger within a new block, if it occurs there."""
        trig = task.ref_trigger
        pre = trig.pretrig_samples
        first_ok = max(0, pre - start)  # DAQmx needs the pretrigger samples first
        if first_ok >= y.shape[1]:
            return None
        rate = task.timing.rate_Hz
        state = task.trig_state.setdefault("ref", {})
        if trig.trig_type == TRIG_DIG_EDGE:
            t_from = task.t0 + (start + first_ok) / rate
            t = self._pfi_edge_after(
                trig.dig_src, trig.dig_edge, t_from, task.t0 + (start + y.shape[1]) / rate
            )
            if t is None:
                return None
            # (t − t0)·rate is already the edge's sample number, not an offset in the block
            return max(start + first_ok, math.ceil((t - task.t0) * rate - 1e-9))
        if trig.trig_type in (TRIG_ANLG_EDGE, TRIG_ANLG_WIN):
            src = trig.anlg_src if trig.trig_type == TRIG_ANLG_EDGE else trig.win_src
            row = self.trigger_source_channel(task, src)
            signal = y[row, first_ok:] if row is not None else np.zeros(y.shape[1] - first_ok)
            k = self._crossing(trig, signal, state)
            return None if k is None else start + first_ok + k
        return None
