"""Writes that never clobber (labrig/output_file.py), and `labrig export --out` through them.

The targets are the things a careless path names: a device (a private copy of /dev/full
and /dev/null made with mknod where the tests run as root, so a regression replaces the
copy, never the system's node), a FIFO (writing into one blocks until a reader comes), a
folder, a symbolic link, a folder nobody may write in, and a file-size limit that makes the
disk "full" for the writing process (RLIMIT_FSIZE, enforced for root too).
"""

from __future__ import annotations

import os
import resource
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from labrig.cli import main
from labrig.output_file import OutputError, make_folder, write_atomic, write_text
from tests.labrig.test_cli_export import session_path

__all__ = ["session_path"]  # the fixture, imported for pytest


def _device(tmp_path: Path, name: str, minor: int) -> Path:
    """A character device like /dev/<name> (mem major 1), in the test's folder."""
    if os.geteuid() != 0:
        return Path(f"/dev/{name}")  # not root: the system's own cannot be replaced anyway
    path = tmp_path / name
    os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, minor))
    return path


def _no_temp_left(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_a_regular_file_is_replaced_whole_and_keeps_its_permissions(tmp_path: Path) -> None:
    path = tmp_path / "a.csv"
    path.write_text("old\n")
    path.chmod(0o640)
    write_text(path, "new\n")
    assert path.read_text() == "new\n" and stat.S_IMODE(path.stat().st_mode) == 0o640
    assert _no_temp_left(tmp_path)


def test_a_new_file_gets_the_umask_permissions(tmp_path: Path) -> None:
    old = os.umask(0o027)
    try:
        write_text(tmp_path / "b.csv", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "b.csv").stat().st_mode) == 0o640


@pytest.mark.parametrize(("name", "minor", "kind"), [("full", 7, "a character device"),
                                                     ("null", 3, "a character device")])
def test_a_device_is_refused_and_left_a_device(tmp_path: Path, name, minor, kind) -> None:
    """Guards the export that, as root, replaced /dev/full with a regular file."""
    device = _device(tmp_path, name, minor)
    before = os.stat(device)
    with pytest.raises(OutputError, match=f"is {kind}; labrig writes only a regular file"):
        write_text(device, "x")
    after = os.stat(device)
    assert stat.S_ISCHR(after.st_mode) and after.st_rdev == before.st_rdev
    assert after.st_ino == before.st_ino  # the very node, not a new one


def test_a_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    done = threading.Event()
    raised: list[BaseException] = []

    def attempt() -> None:
        try:
            write_text(fifo, "x")
        except BaseException as exc:
            raised.append(exc)
        done.set()

    threading.Thread(target=attempt, daemon=True).start()
    assert done.wait(5), "writing blocked on the FIFO"
    assert isinstance(raised[0], OutputError) and "FIFO" in str(raised[0])
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_a_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="is a folder"):
        write_text(tmp_path, "x")


def test_a_symbolic_link_is_followed_and_stays_a_link(tmp_path: Path) -> None:
    real = tmp_path / "real.csv"
    real.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    assert write_text(link, "new") == real
    assert link.is_symlink() and real.read_text() == "new"
    dangling = tmp_path / "dangling.csv"
    dangling.symlink_to(tmp_path / "made.csv")
    write_text(dangling, "made")
    assert dangling.is_symlink() and (tmp_path / "made.csv").read_text() == "made"


def test_a_link_to_a_device_is_refused_like_the_device(tmp_path: Path) -> None:
    device = _device(tmp_path, "full", 7)
    link = tmp_path / "out.csv"
    link.symlink_to(device)
    with pytest.raises(OutputError, match=r"a link to .*is a character device"):
        write_text(link, "x")
    assert link.is_symlink() and stat.S_ISCHR(os.stat(device).st_mode)


def test_a_folder_nobody_may_write_in_is_one_line(tmp_path: Path) -> None:
    locked = Path("/proc") if os.geteuid() == 0 else tmp_path / "locked"
    if locked != Path("/proc"):
        locked.mkdir()
        locked.chmod(0o555)
    with pytest.raises(OutputError, match="cannot write"):
        write_text(locked / "x.csv", "x")
    with pytest.raises(OutputError, match="does not exist"):
        write_text(tmp_path / "nope" / "x.csv", "x")


def test_a_full_disk_mid_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    """The write fails after the first block (a file-size limit in a child process, which
    the kernel enforces with EFBIG as a full disk would with ENOSPC)."""
    path = tmp_path / "a.csv"
    path.write_text("precious\n")
    script = (
        "import resource, sys\n"
        "from labrig.output_file import OutputError, write_atomic\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.RLIM_INFINITY))\n"
        "try:\n"
        "    write_atomic(sys.argv[1], lambda fh: fh.write('x' * 100000))\n"
        "except OutputError as exc:\n"
        "    print(exc)\n"
    )
    out = subprocess.run([sys.executable, "-c", script, str(path)], capture_output=True,
                         text=True, timeout=60)
    assert "cannot write (File too large)" in out.stdout, out
    assert path.read_text() == "precious\n" and _no_temp_left(tmp_path)


def test_an_error_of_the_writer_itself_is_not_the_targets(tmp_path: Path) -> None:
    def broken(fh) -> None:
        fh.write("half")
        raise ValueError("a bug")

    with pytest.raises(ValueError, match="a bug"):
        write_atomic(tmp_path / "a.csv", broken)
    assert not (tmp_path / "a.csv").exists() and _no_temp_left(tmp_path)


def test_make_folder_refuses_a_file_in_the_way(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputError, match="is not a folder"):
        make_folder(tmp_path / "f")
    assert make_folder(tmp_path / "a" / "b").is_dir()


# -- labrig export --out ---------------------------------------------------------------------------
def _export(session: Path, target: Path, capsys) -> tuple[int, str]:
    capsys.readouterr()
    code = main(["export", str(session), "--points", "--out", str(target)])
    return code, capsys.readouterr().err


@pytest.mark.parametrize("what", ["device", "fifo", "folder", "locked", "missing folder"])
def test_export_refuses_in_one_line_exit_2(session_path: Path, tmp_path: Path, capsys, what):
    targets = {
        "device": lambda: _device(tmp_path, "full", 7),
        "fifo": lambda: (os.mkfifo(tmp_path / "p"), tmp_path / "p")[1],
        "folder": lambda: tmp_path,
        "locked": lambda: Path("/proc/x.csv") if os.geteuid() == 0 else _locked(tmp_path),
        "missing folder": lambda: tmp_path / "nope" / "x.csv",
    }
    target = targets[what]()
    before = sorted(p.name for p in tmp_path.iterdir())
    code, err = _export(session_path, target, capsys)
    assert code == 2 and err.count("\n") == 1 and str(target) in err, err
    assert "internal error" not in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def _locked(tmp_path: Path) -> Path:
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o555)
    return folder / "x.csv"


def test_export_into_a_full_file_system_is_one_line_exit_2(session_path: Path, tmp_path: Path):
    out = tmp_path / "raw.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "labrig.cli", "export", str(session_path), "--raw", "--out",
         str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (8192, 8192)),
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "File too large" in proc.stderr, proc.stderr
    assert not out.exists() and _no_temp_left(tmp_path)
