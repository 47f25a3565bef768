"""GUI scripts: a TOML list of user actions, checked in full before the window opens.

    [[action]]
    do = "set"                 # set a control by the label a person reads beside it
    control = "DC voltage Φ_DC"
    value = "1000 V"           # typed into the field as a person would (units allowed)

    [[action]]
    do = "wait"                # let time pass (seconds) …
    seconds = 10
    until = "hv_on"            # … or less: until the measured HV is on (or "hv_off",
                               #   "idle", "locked": the tracking loop is locked)

    [[action]]
    do = "mode"                # click a mode's tab: "sweep" or "track"
    value = "track"

Actions: mode (value), set, start, pause, resume, abort, estop, acknowledge, wait
(seconds, optional until), wait_idle (timeout_s), screenshot (name), replay (file), quit.
A `set` names a control of the mode shown at that point of the script. The format and
the report are documented in docs/gui.md. Plain Python (no Qt): `labrig.gui.script_runner`
plays a `Script` on the window.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from labrig.models.config_reader import ConfigReader
from labrig.models.errors import ConfigError

ACTIONS = (
    "mode",
    "set",
    "start",
    "pause",
    "resume",
    "abort",
    "estop",
    "acknowledge",
    "wait",
    "wait_idle",
    "screenshot",
    "replay",
    "quit",
)
UNTIL = ("hv_on", "hv_off", "idle", "locked")
#: The measurement modes a `mode` action can choose (the tabs of the controls).
MODES = ("sweep", "track")
#: How long `wait_idle` waits by default, and an `estop` for the HV to be measured off.
DEFAULT_IDLE_TIMEOUT_S = 300.0
ESTOP_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class Action:
    do: str
    where: str  # "action[3]" for messages
    control: str = ""
    value: str = ""
    seconds: float = 0.0
    until: str = ""
    name: str = ""
    file: Path | None = None


@dataclass(frozen=True)
class Script:
    source: Path
    actions: list[Action] = field(default_factory=list)


def load_script(path: str | Path) -> Script:
    """Read and check a script; a bad one is a ConfigError naming the action and the key."""
    path = Path(path)
    doc = ConfigReader.open(path)
    actions = []
    for i, t in enumerate(doc.tables("action")):
        do = t.string("do", choices=ACTIONS)
        where = f"action[{i}] ({do})"
        if do == "mode":
            actions.append(Action(do, where, value=t.string("value", choices=MODES)))
        elif do == "set":
            control = t.string("control")
            try:
                value = f"{t.number('value'):g}"
            except ConfigError:  # not a number: text such as "1000 V" or "adaptive"
                value = t.string("value")
            actions.append(Action(do, where, control=control, value=value))
        elif do == "wait":
            seconds = t.number("seconds", gt=0, le=86_400)
            until = t.string("until", default="", choices=("", *UNTIL))
            actions.append(Action(do, where, seconds=seconds, until=until))
        elif do == "wait_idle":
            timeout = t.number("timeout_s", default=DEFAULT_IDLE_TIMEOUT_S, gt=0, le=86_400)
            actions.append(Action(do, where, seconds=timeout))
        elif do == "screenshot":
            name = t.string("name")
            if not name or "/" in name or "\\" in name:
                raise t.fail("name", name, "must be a file name without folders")
            actions.append(Action(do, where, name=name if name.endswith(".png") else name + ".png"))
        elif do == "replay":
            file = (path.parent / t.string("file")).resolve()
            if not file.is_file():
                raise t.fail("file", str(file), "no such session file")
            actions.append(Action(do, where, file=file))
        else:
            actions.append(Action(do, where))
        t.done()
    doc.done()
    if not actions:
        raise doc.fail("action", [], "a script needs at least one [[action]]")
    return Script(path, actions)
