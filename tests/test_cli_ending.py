"""How a command ends when its reader or its user stops it (tailsitter_fmu/cli/ending.py, docs/usage.md
"Exit status"): a reader of standard output that leaves early ends every command that writes there in
silence, with 141 or 0, never Python's 120 and "Exception ignored ... BrokenPipeError"; Ctrl-C ends a
command at work with 130 and one line, no traceback, nothing half-written.  (The export's own case is
in test_export.py, the SITL flight's Ctrl-C in test_sitl_flight.py.)"""

from __future__ import annotations

import random
import signal
import subprocess
from pathlib import Path

import pytest

from cli_support import READERS, command, env_for, interrupt_when, leave_early
from test_sweep import small_file

def _commands(tmp_path: Path) -> dict[str, tuple[list[str], str]]:
    """Commands that write a report of several lines to standard output, cheap to run: (arguments, module)."""
    (tmp_path / "exported").mkdir(exist_ok=True)
    return {
        "sitl --export": (["sitl", "ardupilot", "--export", str(tmp_path / "exported")], "tailsitter_fmu"),
        "sweep --dry-run": (["sweep", str(small_file(tmp_path)), "--out", str(tmp_path / "study"), "--dry-run"],
                            "tailsitter_fmu"),
        "--help": (["--help"], "tailsitter_fmu"),
        "viewer --help": (["--help"], "viewer"),
    }


@pytest.mark.parametrize("name", ["sitl --export", "sweep --dry-run", "--help", "viewer --help"])
@pytest.mark.parametrize("buffered", [True, False], ids=["buffered", "unbuffered"])
def test_a_reader_that_leaves_early_ends_every_command_quietly(tmp_path: Path, name: str, buffered: bool) -> None:
    """The reader gone before the first line (``| true``): 141 (argparse's --help alone swallows the broken
    pipe when it is raised in its own print, unbuffered: 0); after the first line (``| head -1``): 0 or 141.
    Silent, each of them, buffered (the error met at the last flush) and unbuffered (in the command)."""
    args, module = _commands(tmp_path)[name]
    for reader in READERS:
        code, err = leave_early(args, reader, buffered, cwd=tmp_path, module=module)
        assert err == "", (reader, code, err)
        if reader == "before" and not (name.endswith("--help") and not buffered):
            assert code == 141, (reader, code)
        assert code in (0, 141), (reader, code)


def test_a_reader_that_leaves_at_any_moment_ends_the_command_quietly(tmp_path: Path) -> None:
    """The race itself: the reader leaves at a random moment of the command's life (before it starts,
    while it writes, after it has written everything), 24 times, buffered and not: never a word on
    standard error, never a status other than 0 and 141.  (Before cli/ending.py, about half of these
    ended with 120 and Python's "Exception ignored" when buffered.)"""
    rng = random.Random(27)
    args, module = _commands(tmp_path)["sitl --export"]
    got = []
    for i in range(24):
        code, err = leave_early(args, rng.uniform(0.0, 1.0), buffered=i % 2 == 0, cwd=tmp_path, module=module)
        assert err == "" and code in (0, 141), (i, code, err)
        got.append(code)
    assert set(got) <= {0, 141}


def test_ctrl_c_while_a_simulation_runs_ends_it_with_130_and_writes_nothing(tmp_path: Path) -> None:
    """``simulate`` of a long hover, SIGINT once its progress bar shows: status 130, ``interrupted``,
    no traceback, no result file (nor a temporary one)."""
    scen = tmp_path / "long.toml"
    scen.write_text('[scenario]\nkind = "hover"\n[hover]\nduration = 3600.0\n[gust]\nspeed = 0.0\n')
    out = tmp_path / "long.csv"
    proc = subprocess.Popen(command(["simulate", str(scen), "--out", str(out)]), cwd=tmp_path, env=env_for(True),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    text = interrupt_when(proc, lambda s: "step/s" in s)
    assert proc.returncode == 130, text
    assert text.rstrip().endswith("interrupted") and "Traceback" not in text, text
    assert not out.exists() and not list(tmp_path.glob("*.tmp*")), list(tmp_path.iterdir())


def test_ctrl_c_ends_the_viewer_serving_a_file_with_0(tmp_path: Path) -> None:
    """The viewer serves until Ctrl-C: that is how it ends, so with 0 (the ``--live`` commands alike,
    test_viewer_live.py and test_sitl_live.py)."""
    from viewer.export import free_port
    from viewer.synthetic import hover_to_cruise, write_csv

    flight = tmp_path / "flight.csv"
    write_csv(str(flight), hover_to_cruise(duration=4.0, rate=50.0))
    proc = subprocess.Popen(command([str(flight), "--port", str(free_port())], "viewer"), cwd=tmp_path,
                            env=env_for(True), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    text = interrupt_when(proc, lambda s: "viewer: open http://" in s)
    assert proc.returncode == 0 and "Traceback" not in text, text


def test_sigint_status_is_what_a_shell_reports() -> None:
    from tailsitter_fmu.cli.ending import SIGINT_STATUS, SIGPIPE_STATUS

    assert (SIGINT_STATUS, SIGPIPE_STATUS) == (128 + signal.SIGINT, 128 + signal.SIGPIPE)
