"""DAQmx software events of the virtual card: every N samples, done, sample complete.

The device queues an event when its counts cross a boundary or a task ends; each open event
stream (servicer.py) drains its queue and advances the device while it waits. Mixed into
`VirtualDevice`.
"""

from __future__ import annotations

from nidaqmx.constants import (
    EveryNSamplesEventType,
    Signal,
)

from labrig.drivers.sim.daqmx.errors import DaqmxError, E, bad_value
from labrig.drivers.sim.daqmx.tasks import EventRegistration, VirtualTask

ACQUIRED_INTO_BUFFER = EveryNSamplesEventType.ACQUIRED_INTO_BUFFER.value
TRANSFERRED_FROM_BUFFER = EveryNSamplesEventType.TRANSFERRED_FROM_BUFFER.value
SAMPLE_COMPLETE = Signal.SAMPLE_COMPLETE.value


class Events:
    """Event registration and delivery of `VirtualDevice` (a mixin: it works on the device)."""

    def register(
        self, task_name: str, kind: str, n_samples: int = 0, event_type: int = 0
    ) -> EventRegistration:
        with self.lock:
            task = self.task(task_name)
            if task.running:
                raise DaqmxError(
                    E.CANNOT_REGISTER_DA_QMX_SOFTWARE_EVENT_WHILE_TASK_IS_RUNNING, task=task.name
                )
            if kind == "every_n":
                acquired = event_type == ACQUIRED_INTO_BUFFER
                if event_type not in (ACQUIRED_INTO_BUFFER, TRANSFERRED_FROM_BUFFER):
                    raise bad_value("every_n_samples_event_type", event_type, "", task.name)
                if acquired and task.channels and not task.is_input:
                    raise DaqmxError(
                        E.EVERY_N_SAMPLES_ACQ_INTO_BUFFER_EVENT_NOT_SUPPORTED_BY_DEVICE,
                        task=task.name,
                    )
                if not acquired and task.is_input:
                    raise DaqmxError(
                        E.EVERY_N_SAMPS_TRANSFERRED_FROM_BUFFER_EVENT_NOT_SUPPORTED_BY_DEVICE,
                        task=task.name,
                    )
                if n_samples <= 0:
                    raise bad_value("every N samples event interval", n_samples, "N > 0", task.name)
            if task.registration(kind) is not None:
                code = {
                    "done": E.DONE_EVENT_ALREADY_REGISTERED,
                    "every_n": E.EVERY_N_SAMPS_ACQ_INTO_BUFFER_EVENT_ALREADY_REGISTERED
                    if event_type == ACQUIRED_INTO_BUFFER
                    else E.EVERY_N_SAMPS_TRANSFERRED_FROM_BUFFER_EVENT_ALREADY_REGISTERED,
                    "signal": E.SIGNAL_EVENT_ALREADY_REGISTERED,
                }[kind]
                raise DaqmxError(code, task=task.name)
            if kind == "signal" and event_type != SAMPLE_COMPLETE:
                raise bad_value(
                    "signal_id",
                    event_type,
                    "the virtual card signals sample complete only",
                    task.name,
                )
            reg = EventRegistration(
                kind, n_samples=n_samples, event_type=event_type, next_count=n_samples
            )
            task.events.append(reg)
            return reg

    def unregister(self, task_name: str, kind: str) -> None:
        with self.lock:
            task = self.task(task_name)
            reg = task.registration(kind)
            if reg is not None:
                reg.closed = True
                task.events.remove(reg)
            self.changed.notify_all()

    def _post_events(self, task: VirtualTask) -> None:
        if not task.events or not task.hw_timed or not task.running:
            return  # a stopped task's counts belong to its last run
        count = task.acquired - task.first_sample if task.is_input else task.generated
        for reg in task.events:
            if reg.closed:
                continue
            if reg.kind == "every_n":
                while count >= reg.next_count:
                    reg.events.put((reg.event_type, reg.n_samples))
                    reg.next_count += reg.n_samples
                    self.changed.notify_all()
            elif reg.kind == "signal" and task.running:
                step = max(reg.n_samples, 1)
                while count >= max(reg.next_count, 1):
                    reg.events.put((reg.event_type,))
                    reg.next_count = max(reg.next_count, 1) + step
                    self.changed.notify_all()
        if (
            task.running
            and not task.done_reported
            and (task.error is not None or self.finished(task))
        ):
            self._done(task)

    def _done(self, task: VirtualTask) -> None:
        if task.done_reported:
            return
        task.done_reported = True
        status = task.error.code if task.error is not None else 0
        for reg in task.events:
            if reg.kind == "done" and not reg.closed:
                reg.events.put((status,))
        self.changed.notify_all()

    def next_event_time(self, task: VirtualTask) -> float:
        """Seconds until the next event of `task` is due (bounded: events poll)."""
        if not task.running or not task.hw_timed or task.armed:
            return 0.02
        return max(1e-3, min(0.02, 1.0 / task.timing.rate_Hz))
