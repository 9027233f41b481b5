"""`tailsitter-fmu sitl ardupilot` when things go wrong: no ArduPilot binary, one that does not start,
one that starts and sends nothing (and ignores SIGTERM), one that sends garbage, bad mixer and mission
files, ports in use.  Each: a clear message and a non-zero exit, every wait bounded, no process left
behind, nothing half-written.  (The fakes here are ArduPilot's faults; the flights themselves are flown
by the real ArduPlane in tests/test_sitl_flight.py.)"""

from __future__ import annotations

import errno
import os
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from sitl_support import ROOT, instance, servo_packet
from tailsitter_fmu.sitl.ardupilot import ports

CLI = [sys.executable, "-m", "tailsitter_fmu", "sitl", "ardupilot"]


def run_cli(*args: str | Path, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=ROOT, timeout=timeout)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:   # a zombie is gone for our purposes
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def fake(tmp_path: Path, body: str) -> Path:
    """An executable Python script standing in for arduplane (it writes its pid to pid.txt)."""
    p = tmp_path / "arduplane"
    p.write_text(f"#!{sys.executable}\n" + textwrap.dedent("""
        import os, socket, struct, sys, time
        open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "pid.txt"), "w").write(str(os.getpid()))
        I = int(sys.argv[sys.argv.index("-I") + 1])
        """) + textwrap.dedent(body))
    p.chmod(0o755)
    return p


def never_started(tmp_path: Path) -> Path:
    """A stand-in arduplane for runs refused before anything starts (so that they need no ArduPlane build):
    were it started, it would leave never/pid.txt."""
    (tmp_path / "never").mkdir(exist_ok=True)
    return fake(tmp_path / "never", "sys.exit(1)\n")


def test_no_ardupilot_binary_is_refused_before_anything_starts(tmp_path: Path, fmu_path: Path) -> None:
    out = tmp_path / "f.csv"
    r = run_cli("--mission", "circuit", "--ardupilot", tmp_path / "nope", "--out", out, "--fmu", fmu_path)
    assert r.returncode == 2 and "no such file" in r.stderr and "ArduPlane SITL binary" in r.stderr
    (tmp_path / "plain").write_text("x")
    r = run_cli("--mission", "circuit", "--ardupilot", tmp_path / "plain", "--out", out, "--fmu", fmu_path)
    assert r.returncode == 2 and "is not executable" in r.stderr
    assert not out.exists()


def test_inputs_and_outputs_that_would_lose_a_file_are_refused_before_anything_starts(tmp_path: Path,
                                                                                     fmu_path: Path) -> None:
    """--out named like ArduPilot's log, --out (or the log beside it) over one of the run's own input
    files, a file that is not text, an empty --mission, a directory that is no ArduPilot checkout: each a
    one-line error naming it, exit 2, no traceback, and the files untouched."""
    from tailsitter_fmu.sitl.mixer import default_mixer_text

    mix = tmp_path / "mix.toml"
    mix.write_text(default_mixer_text())
    settings = tmp_path / "f.bin"
    settings.write_text("[wind]\nspeed = 1.0\n")
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00bad")
    before = {p: p.read_bytes() for p in (mix, settings, binary)}
    cases = [
        (["--mission", "circuit", "--out", tmp_path / "flight.bin"],
         "--out '" + str(tmp_path / "flight.bin") + "': ArduPilot's log is written beside the CSV as flight.bin"),
        (["--mission", "circuit", "--mixer", mix, "--out", mix], "is one of the run's inputs"),
        (["--mission", "circuit", "--settings", settings, "--out", tmp_path / "f.csv"],
         "the log beside --out '" + str(tmp_path / "f.bin") + "' is one of the run's inputs"),
        (["--mission", "circuit", "--mixer", binary], "mixer file '" + str(binary) + "' is not a text (UTF-8) file: "
         "byte 0 is 0xff"),
        (["--mission", "circuit", "--params", binary], "parameter file '" + str(binary) + "' is not a text (UTF-8) "
         "file"),
        (["--mission", ""], "--mission '': name a mission file"),
        (["--mission", "circuit", "--ardupilot", tmp_path], "is a directory without arduplane or "
         "build/sitl/bin/arduplane"),
    ]
    never = never_started(tmp_path)
    for args, words in cases:
        r = run_cli("--ardupilot", never, *args, "--fmu", fmu_path, "-I", instance(2), "--startup-timeout", "5")
        assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)
        assert "started" not in r.stdout, (args, r.stdout)
    assert not (never.parent / "pid.txt").exists()
    assert {p: p.read_bytes() for p in before} == before
    assert not (tmp_path / "f.csv").exists() and not (tmp_path / "flight.bin").exists()


def test_an_ardupilot_that_does_not_start_is_reported_with_what_it_printed(tmp_path: Path, fmu_path: Path) -> None:
    b = fake(tmp_path, 'print("fatal: cannot open eeprom.bin"); sys.exit(3)\n')
    out = tmp_path / "f.csv"
    r = run_cli("--mission", "circuit", "--ardupilot", b, "--out", out, "--fmu", fmu_path, "-I", instance(3),
                "--startup-timeout", "20")   # (run_cli's timeout bounds the wait)
    assert r.returncode == 1
    assert "exit status 3" in r.stderr and "cannot open eeprom.bin" in r.stderr, r.stderr
    assert not out.exists()


def test_an_ardupilot_that_dies_is_reported_with_its_repeated_lines_once(tmp_path: Path, fmu_path: Path) -> None:
    """ArduPilot prints "Loaded defaults from ..." once per parameter file every time it reads them: a run of
    identical lines is shown once with its count, so that the lines before it (the reason) still show."""
    b = fake(tmp_path, textwrap.dedent("""
        print("Starting sketch 'ArduPlane'")
        print("Config error: SERVO1_FUNCTION out of range")
        for _ in range(8):
            print("Loaded defaults from /somewhere/mavion.parm")
        print("Loaded defaults from /somewhere/other.parm")
        sys.exit(3)
        """))
    r = run_cli("--mission", "circuit", "--ardupilot", b, "--out", tmp_path / "f.csv", "--fmu", fmu_path,
                "-I", instance(9), "--startup-timeout", "20")
    assert r.returncode == 1 and "exit status 3" in r.stderr, r.stderr
    said = r.stderr[r.stderr.index("it printed:"):].splitlines()[1:]
    assert said == ["Starting sketch 'ArduPlane'", "Config error: SERVO1_FUNCTION out of range",
                    "Loaded defaults from /somewhere/mavion.parm (8 times)",
                    "Loaded defaults from /somewhere/other.parm"], r.stderr


def test_repeated_lines_collapse_in_order_with_their_count() -> None:
    from tailsitter_fmu.sitl.console import collapse

    assert collapse([]) == []
    assert collapse(["a", "a", "b", "a", "c", "c", "c"]) == ["a (2 times)", "b", "a", "c (3 times)"]
    assert collapse(["x"] * 8) == ["x (8 times)"]


@pytest.mark.parametrize("ignore_term", [False, True])
def test_an_ardupilot_that_sends_nothing_times_out_and_is_stopped(tmp_path: Path, fmu_path: Path,
                                                                 ignore_term: bool) -> None:
    """It listens for MAVLink and never sends a servo packet; one that ignores SIGTERM is killed."""
    b = fake(tmp_path, ("import signal; signal.signal(signal.SIGTERM, signal.SIG_IGN)\n" if ignore_term else "")
             + textwrap.dedent("""
        s = socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", 5760 + 10 * I)); s.listen(1)
        c, _ = s.accept()
        while True:
            time.sleep(1)
        """))
    out = tmp_path / "f.csv"
    r = run_cli("--mission", "circuit", "--ardupilot", b, "--out", out, "--fmu", fmu_path, "-I", instance(4),
                "--startup-timeout", "3")
    assert r.returncode == 1, r.stderr
    # it gave up after the 3 s asked (not the default 60 s): it says so (run_cli's timeout bounds the whole)
    assert "sent no servo packet for 3 s (none at all since it started)" in r.stderr, r.stderr
    pid = int((tmp_path / "pid.txt").read_text())
    assert not alive(pid), "the fake ArduPilot was left running"
    assert not out.exists() and not out.with_suffix(".bin").exists()


def test_an_ardupilot_that_sends_garbage_is_refused_naming_the_packet(tmp_path: Path, fmu_path: Path) -> None:
    b = fake(tmp_path, """
        s = socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", 5760 + 10 * I)); s.listen(1)
        c, _ = s.accept()
        u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        while True:
            u.sendto(struct.pack("<HHI16H", 4242, 1200, 0, *([1500] * 16)), ("127.0.0.1", 9002 + 10 * I))
            time.sleep(0.5)
        """)
    r = run_cli("--mission", "circuit", "--ardupilot", b, "--out", tmp_path / "f.csv", "--fmu", fmu_path,
                "-I", instance(9), "--startup-timeout", "20")
    assert r.returncode == 1
    assert "40 bytes with magic 4242" in r.stderr and "not an ArduPilot JSON servo packet" in r.stderr, r.stderr
    assert not alive(int((tmp_path / "pid.txt").read_text()))


def test_bad_files_and_options_are_refused_before_anything_starts(tmp_path: Path, fmu_path: Path) -> None:
    out = tmp_path / "f.csv"
    (tmp_path / "mixer.toml").write_text("[omega3]\nservo = 1\n")
    (tmp_path / "m.waypoints").write_text("QGC WPL 110\n0 1 0 16 0 0 0 0 43.5 1.4 150 1\n1 0 3 84 0 0\n")
    cases = [
        (["--mixer", tmp_path / "mixer.toml"], "unknown output 'omega3'"),
        (["--mission", tmp_path / "m.waypoints"], "m.waypoints:3: 6 fields"),
        (["--mission", tmp_path / "none.waypoints"], "cannot read mission file"),
        (["--set", "mass=-1"], "'mass'"),
        (["--wind", "-3"], "[wind] speed = -3"),
        (["--home", "91,0,0,0"], "--home '91,0,0,0'"),
        (["--speedup", "0"], "--speedup 0"),
        (["--record-rate", "5000"], "at most the physics rate"),
        (["--attach", "--mission", "circuit"], "--attach serves"),
        (["--out", tmp_path / "no" / "f.csv"], "does not exist"),
    ]
    never = never_started(tmp_path)
    for extra, words in cases:
        args = ["--ardupilot", never, "--fmu", fmu_path, "--out", out, "-I", instance(6), *extra]
        if "--mission" not in extra:
            args = ["--mission", "circuit", *args]
        r = run_cli(*args, timeout=60)
        assert r.returncode == 2 and words in r.stderr and r.stderr.startswith("error: "), (extra, r.stderr)
    assert not out.exists() and not (never.parent / "pid.txt").exists()


def _hold_ports(k: int) -> tuple[int, socket.socket, socket.socket] | None:
    """Instance ``instance(k)`` with its UDP (JSON) and TCP (MAVLink) ports bound here at once, or None when
    a process that takes no claim (another checkout's ArduPlane, one started by hand) got one first."""
    n = instance(k)
    tcp, udp = ports(n)
    u, t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM), socket.socket()
    t.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # (as ArduPilot binds it: a TIME_WAIT is no obstacle)
    try:
        u.bind(("127.0.0.1", udp))
        t.bind(("127.0.0.1", tcp))
        t.listen(1)
    except OSError as e:
        assert e.errno == errno.EADDRINUSE, e
        u.close(), t.close()
        return None
    return n, u, t


def test_ports_in_use_are_refused_naming_the_instance(tmp_path: Path, fmu_path: Path) -> None:
    """The JSON port in use (checked first), then the MAVLink port: each refused naming it and the instance."""
    never = never_started(tmp_path)
    held = next(h for h in (_hold_ports(k) for k in (7, 19, 20, 21)) if h is not None)
    n, u, t = held
    tcp, udp = ports(n)
    try:
        r = run_cli("--mission", "circuit", "--ardupilot", never, "--fmu", fmu_path, "--out", tmp_path / "f.csv",
                    "-I", n)
        assert r.returncode == 2 and f"UDP port {udp}" in r.stderr and "pick another instance" in r.stderr, r.stderr
        u.close()
        r = run_cli("--mission", "circuit", "--ardupilot", never, "--fmu", fmu_path, "--out", tmp_path / "f.csv",
                    "-I", n)
        assert r.returncode == 2 and f"TCP port {tcp}" in r.stderr, r.stderr
    finally:
        u.close(), t.close()
    assert not (never.parent / "pid.txt").exists()


def test_servo_packets_the_bridge_refuses_do_not_leave_a_half_written_csv(tmp_path: Path, fmu_path: Path) -> None:
    """A fake that serves some good frames, then a PWM out of range: the error names the servo; the CSV
    holds the frames flown, complete (a result file that reads back)."""
    from tailsitter_fmu.simulation import read_result

    b = fake(tmp_path, """
        s = socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", 5760 + 10 * I)); s.listen(1)
        c, _ = s.accept()
        u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); u.settimeout(5)
        for k in range(2400):
            pwm = [1500, 1500, 1000, 1000] if k < 2000 else [1500, 1500, 2600, 1000]
            u.sendto(struct.pack("<HHI16H", 18458, 1200, k, *(pwm + [0] * 12)), ("127.0.0.1", 9002 + 10 * I))
            u.recvfrom(4096)
        time.sleep(60)
        """)
    out = tmp_path / "f.csv"
    r = run_cli("--mission", "circuit", "--ardupilot", b, "--out", out, "--fmu", fmu_path, "-I", instance(8),
                "--startup-timeout", "20")
    assert r.returncode == 1 and "SERVO3" in r.stderr and "2600 us" in r.stderr, r.stderr
    res = read_result(out)
    assert res["time"][-1] == pytest.approx(2000 / 1200, abs=0.02)
    assert not alive(int((tmp_path / "pid.txt").read_text()))
