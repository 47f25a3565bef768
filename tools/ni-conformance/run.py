"""Run NI's nidaqmx-python component tests in gRPC mode against `labrig sim-server`.

    .venv/bin/python tools/ni-conformance/run.py --ni-git /path/to/nidaqmx-python.git
    .venv/bin/python tools/ni-conformance/run.py --ni /tmp/nidaqmx-python task/test_timing.py

`--ni` is a checkout (or `git archive` extract) of github:ni/nidaqmx-python; `--ni-git` a
bare git directory whose HEAD is extracted to a temporary folder. Nothing of NI's is copied
into this repository. Optional FILES (relative to tests/component) run part of the suite.

Prints one row per test file (pass / fail / error / skip / xfail), the totals, the share of
applicable tests that pass, and every failure and skip grouped by category: missing
feature, wrong semantics, device model not emulated, out of scope. `--markdown FILE` writes
the same as Markdown (the table in docs/virtual-device.md comes from it). Exit code 0 when
the run completed (whatever the results), 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import tomllib
import xml.etree.ElementTree as ET
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
RESULTS = ("passed", "failed", "error", "skipped", "xfailed")

#: Test files of what the PXIe-6361 and its driver do not offer, and why (decision 0029:
#: counters, the watchdog, in-session scales, every AI channel type, TEDS and TDMS logging
#: are the card's or the driver's, so their tests apply, whether emulated or not).
OUT_OF_SCOPE: dict[str, str] = {
    "system/storage/": "NI MAX storage (persisted tasks, channels, scales): no MAX database",
    "system/_collections/test_persisted_": "NI MAX storage: no MAX database",
    "stream_readers/test_power_readers_ai.py": "power channels (TestScale power modules)",
}


#: (subsystem, test-file patterns): how the applicable tests split by the card's subsystems.
SUBSYSTEMS: list[tuple[str, tuple[str, ...]]] = [
    ("digital", ("digital", "_di", "_do")),
    ("analog", ("analog", "_ai", "_ao", "channel_properties")),
    ("timing", ("timing",)),
    ("trigger", ("trigger", "export_signals")),
    ("stream", ("in_stream", "out_stream")),
    ("task", ("test_task", "test_interpreter")),
    ("system", ("system/",)),
]


def subsystem(file: str) -> str:
    for name, patterns in SUBSYSTEMS:
        if any(p in file for p in patterns):
            return name
    return "other"


@dataclass
class Case:
    file: str  # relative to tests/component
    name: str
    result: str
    message: str

    @property
    def id(self) -> str:
        return f"{self.file}::{self.name}"


def out_of_scope(file: str) -> str | None:
    for prefix, why in OUT_OF_SCOPE.items():
        if file.startswith(prefix):
            return why
    return None


def load_known(path: Path) -> list[dict[str, str]]:
    """Known failures: [[failure]] test (glob on file::name) and/or match (regex on the
    message), category, reason."""
    if not path.is_file():
        return []
    return list(tomllib.loads(path.read_text(encoding="utf-8")).get("failure", []))


def _glob(pattern: str, text: str) -> bool:
    rx = "".join(".*" if c == "*" else re.escape(c) for c in pattern)
    return re.fullmatch(rx, text) is not None


def classify(case: Case, known: list[dict[str, str]]) -> tuple[str, str]:
    """(category, reason) of a test that did not pass."""
    scope = out_of_scope(case.file)
    if scope:
        return "out of scope", scope
    msg = case.message
    if case.result == "skipped":
        if "Could not detect" in msg or "device model not emulated" in msg:
            first = msg.split(". Cannot proceed")[0].split("\n")[0]
            return "device model not emulated", first.removeprefix("Skipped: ")
        return "skipped by NI", msg.split("\n")[0]
    if case.result == "xfailed":
        return "expected to fail by NI", "NI marks it xfail: " + _first(msg)
    for entry in known:
        by_test = "test" not in entry or _glob(entry["test"], case.id)
        by_text = "match" not in entry or re.search(entry["match"], msg) is not None
        if by_test and by_text:
            return entry["category"], entry["reason"]
    device = re.search(r"Device Specified: (\S+)|Physical Channel Name: ([^/\s]+)/", msg)
    named = device and (device.group(1) or device.group(2))
    if named and named.lower() not in ("pxi1slot2",):
        return "device model not emulated", f"needs a device of NI's test set-up ({named})"
    if "not supported by the NI gRPC Device Server" in msg or "UNIMPLEMENTED" in msg:
        return "missing feature", "RPC not implemented: " + _first(msg)
    if "-200452" in msg or "is not emulated by the virtual" in msg:
        prop = re.search(r"Property: ([\w.]+ \(0x[0-9A-Fa-f]+\))", msg)
        return "missing feature", "property not emulated: " + (
            prop.group(1) if prop else _first(msg)
        )
    return "wrong semantics", "unexplained: " + _first(msg)


def _first(msg: str) -> str:
    for line in msg.splitlines():
        line = line.strip()
        if line and not line.startswith(("self =", "def ", "@")):
            return line[:200]
    return ""


def parse_junit(path: Path) -> list[Case]:
    cases = []
    for tc in ET.parse(path).getroot().iter("testcase"):
        file = tc.get("file", "")
        if not file:
            file = tc.get("classname", "").replace(".", "/") + ".py"
        file = file.removeprefix("tests/component/")
        result, message = "passed", ""
        for child in tc:
            tag = child.tag
            text = (child.get("message") or "") + "\n" + (child.text or "")
            if tag == "failure":
                result, message = "failed", text
            elif tag == "error":
                result, message = "error", text
            elif tag == "skipped":
                xfail = (child.get("type") or "") == "pytest.xfail"
                result, message = ("xfailed" if xfail else "skipped"), text
        cases.append(Case(file, tc.get("name", ""), result, message.strip()))
    return cases


def summarise(cases: list[Case], known: list[dict[str, str]]) -> str:
    """The Markdown report: per-file table, totals, applicability, failures by category."""
    per_file: dict[str, Counter[str]] = defaultdict(Counter)
    for c in cases:
        per_file[c.file][c.result] += 1
    lines = [
        "| file | tests | pass | fail | error | skip | xfail |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    total: Counter[str] = Counter()
    for file in sorted(per_file):
        n = per_file[file]
        total.update(n)
        mark = " (out of scope)" if out_of_scope(file) else ""
        lines.append(
            f"| {file}{mark} | {sum(n.values())} | " + " | ".join(str(n[r]) for r in RESULTS) + " |"
        )
    lines.append(
        f"| **total** | **{sum(total.values())}** | "
        + " | ".join(f"**{total[r]}**" for r in RESULTS)
        + " |"
    )
    groups: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for c in cases:
        if c.result != "passed":
            category, reason = classify(c, known)
            groups[category][reason].append(f"{c.id} ({c.result})")
    not_applicable = {
        "out of scope",
        "device model not emulated",
        "skipped by NI",
        "expected to fail by NI",
    }
    applicable = [
        c
        for c in cases
        if not out_of_scope(c.file)
        and (c.result == "passed" or classify(c, known)[0] not in not_applicable)
    ]
    passed = sum(c.result == "passed" for c in applicable)
    share = 100.0 * passed / len(applicable) if applicable else 0.0
    by_sub: dict[str, Counter[str]] = defaultdict(Counter)
    for c in applicable:
        by_sub[subsystem(c.file)]["apply"] += 1
        by_sub[subsystem(c.file)]["pass"] += c.result == "passed"
    lines += ["", "| subsystem | apply | pass | share |", "|---|---:|---:|---:|"]
    for name, _ in [*SUBSYSTEMS, ("other", ())]:
        n = by_sub.get(name)
        if n:
            lines.append(
                f"| {name} | {n['apply']} | {n['pass']} | {100.0 * n['pass'] / n['apply']:.1f} % |"
            )
    lines += [
        "",
        f"Tests run: {len(cases)}; do not apply: {len(cases) - len(applicable)} "
        f"(out of scope, device model not emulated, or skipped by NI itself); apply: "
        f"{len(applicable)}; of those pass: {passed} ({share:.1f} %).",
    ]
    order = ["missing feature", "wrong semantics", "device model not emulated"]
    order += sorted(set(groups) - set(order))
    for category in order:
        if category not in groups:
            continue
        count = sum(len(v) for v in groups[category].values())
        lines += ["", f"### {category} ({count})", ""]
        for reason, ids in sorted(groups[category].items(), key=lambda kv: -len(kv[1])):
            lines.append(f"- {reason} — {len(ids)} test(s)")
            if category not in not_applicable or len(ids) <= 3:
                lines += [f"  - `{i}`" for i in sorted(ids)]
    return "\n".join(lines) + "\n"


def _ni_checkout(args: argparse.Namespace, tmp: Path) -> tuple[Path, str]:
    if args.ni_git:
        git = ["git", f"--git-dir={args.ni_git}"]
        commit = subprocess.run(
            [*git, "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dest = tmp / "nidaqmx-python"
        dest.mkdir()
        archive = subprocess.Popen([*git, "archive", "HEAD"], stdout=subprocess.PIPE)
        subprocess.run(["tar", "-x", "-C", str(dest)], stdin=archive.stdout, check=True)
        archive.wait()
        return dest, commit
    ni = Path(args.ni)
    probe = subprocess.run(
        ["git", "-C", str(ni), "rev-parse", "HEAD"], capture_output=True, text=True
    )
    commit = args.ni_commit or (probe.stdout.strip() if probe.returncode == 0 else "unknown")
    return ni, commit


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--ni", help="checkout of github:ni/nidaqmx-python")
    src.add_argument("--ni-git", help="bare git directory of nidaqmx-python (HEAD is used)")
    p.add_argument("--ni-commit", help="the NI commit of --ni, if it is not a git work tree")
    p.add_argument(
        "--config", default=str(HERE / "bench.toml"), help="bench served by labrig sim-server"
    )
    p.add_argument("--markdown", help="write the report as Markdown here")
    p.add_argument("--junit", help="keep pytest's JUnit XML here")
    p.add_argument("--server-log", help="keep labrig sim-server's stderr here")
    p.add_argument("-k", dest="select", help="pytest -k expression: run only matching tests")
    p.add_argument("--timeout", type=float, default=7200, help="seconds for the whole run")
    p.add_argument("files", nargs="*", help="test files under tests/component (default: all)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="ni-conformance-") as tmp_name:
        tmp = Path(tmp_name)
        ni, commit = _ni_checkout(args, tmp)
        if not (ni / "tests" / "component").is_dir():
            print(
                f"run.py: error: {ni} has no tests/component (not nidaqmx-python?)", file=sys.stderr
            )
            return 2
        targets = [f"tests/component/{f}" for f in args.files] or ["tests/component"]
        junit = Path(args.junit) if args.junit else tmp / "junit.xml"
        labrig = Path(sys.executable).with_name("labrig")
        server = [str(labrig), "sim-server", "--config", args.config, "--port", "0"]
        server += ["--unwired-ai", "simulated"]
        env = dict(os.environ)
        env["PYTHONPATH"] = str(HERE)
        env["LABRIG_NI_SERVER_CMD"] = os.environ.get("LABRIG_NI_SERVER_CMD", "\x1f".join(server))
        env["LABRIG_NI_SERVER_LOG"] = args.server_log or str(tmp / "server.log")
        cmd = [
            sys.executable, "-m", "pytest", *targets,
            "-p", "labrig_ni_plugin", "-p", "no:cacheprovider", "-q", "-rN", "--tb=short",
            "-o", "addopts=--strict-markers", "-o", "junit_family=xunit1",
            f"--junitxml={junit}",
        ]  # fmt: skip
        if args.select:
            cmd += ["-k", args.select]
        print(f"NI nidaqmx-python {commit}: {' '.join(targets)}", file=sys.stderr, flush=True)
        try:
            subprocess.run(cmd, cwd=ni, env=env, timeout=args.timeout, stdout=sys.stderr)
        except subprocess.TimeoutExpired:
            print(f"run.py: the suite took more than {args.timeout:g} s", file=sys.stderr)
        if not junit.is_file():
            print("run.py: error: pytest produced no results", file=sys.stderr)
            return 1
        cases = parse_junit(junit)
    report = f"NI nidaqmx-python commit `{commit}`, component tests in gRPC mode.\n\n" + summarise(
        cases, load_known(HERE / "known_failures.toml")
    )
    print(report)
    if args.markdown:
        Path(args.markdown).write_text(report, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
