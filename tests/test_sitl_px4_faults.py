"""`tailsitter-fmu sitl px4` when things go wrong: no PX4 build, one that does not start, one that never
connects, the real PX4 killed or frozen mid-flight, a port in use, a mixer naming an output PX4 does not
have, parameters the build does not know, a mission PX4 would refuse, elevons wired backwards.  Each: a
clear message and a non-zero exit, every wait bounded, no PX4 process or lock file left behind,
nothing half-written.  The faults the real binary can show are shown with it (../shared/px4); the
protocol fake of tests/px4_support.py covers what it cannot be made to do (test_sitl_px4_bridge.py)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from px4_support import px4_instance
from sitl_support import ROOT
from tailsitter_fmu.simulation import read_result
from tailsitter_fmu.sitl.px4 import SIM_PORT, lock_files

CLI = [sys.executable, "-m", "tailsitter_fmu", "sitl", "px4"]


def run_cli(*args: str | Path, timeout: float = 300.0) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=ROOT, timeout=timeout)


def px4_pids(instance: int) -> list[int]:
    """The live px4 processes of ``instance`` (their command line: px4 -d -s ... -i N -w ...)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
            state = (d / "stat").read_text().split()[2]
        except OSError:
            continue
        if state != "Z" and len(cmd) > 6 and cmd[0].endswith(b"px4") and b"-i" in cmd \
                and cmd[cmd.index(b"-i") + 1] == str(instance).encode():
            out.append(int(d.name))
    return out


def assert_nothing_left(instance: int) -> None:
    assert px4_pids(instance) == [], "a PX4 process is left"
    assert not any(f.exists() for f in lock_files(instance)), "PX4's lock or socket file is left"


def fake_build(tmp_path: Path, body: str) -> Path:
    """A build folder whose bin/px4 is a script standing in for PX4 (the ROMFS PX4 needs is only named)."""
    b = tmp_path / "build"
    (b / "bin").mkdir(parents=True)
    (b / "etc" / "init.d-posix").mkdir(parents=True)
    (b / "etc" / "init.d-posix" / "rcS").write_text("# a stand-in\n")
    p = b / "bin" / "px4"
    p.write_text(f"#!{sys.executable}\n" + textwrap.dedent(body))
    p.chmod(0o755)
    return b


def test_no_px4_build_is_refused_before_anything_starts(tmp_path: Path, fmu_path: Path) -> None:
    out = tmp_path / "f.csv"
    r = run_cli("--mission", "circuit", "--px4", tmp_path / "nope", "--out", out, "--fmu", fmu_path)
    assert r.returncode == 2 and "--px4 = '" in r.stderr and "no such file or directory" in r.stderr
    (tmp_path / "empty").mkdir()
    r = run_cli("--mission", "circuit", "--px4", tmp_path / "empty", "--out", out, "--fmu", fmu_path)
    assert r.returncode == 2 and "a directory without bin/px4" in r.stderr and "make px4_sitl_default" in r.stderr
    env = dict(os.environ, TAILSITTER_PX4=str(tmp_path / "gone"))
    r = subprocess.run([*CLI, "--mission", "circuit", "--out", str(out), "--fmu", str(fmu_path)], capture_output=True,
                       text=True, cwd=ROOT, env=env, timeout=60)
    assert r.returncode == 2 and "$TAILSITTER_PX4 = '" in r.stderr
    assert not out.exists() and "Traceback" not in r.stderr


@pytest.mark.requires_px4
def test_bad_inputs_are_refused_before_px4_starts(tmp_path: Path, fmu_path: Path) -> None:
    from tailsitter_fmu.sitl.flight import data_file

    mix = tmp_path / "mix.toml"
    mix.write_text(data_file("mavion-px4-mixer.toml").read_text().replace("output = 5", "output = 17"))
    params = tmp_path / "p.params"
    params.write_text("MPC_THR_HOVR 0.7\n")
    plan = tmp_path / "m.plan"
    plan.write_text(data_file("circuit.plan").read_text().replace('"command": 85', '"command": 16'))
    settings = tmp_path / "s.toml"
    settings.write_text("[sensors]\ngyro = 7.0\n")
    cases = [
        (["--mixer", mix], "output = 17 must be a PX4 output 1..16"),
        (["--defaults", params], "PX4 has no parameter MPC_THR_HOVR (did you mean MPC_THR_HOVER?)"),
        (["--mission", plan], "no landing item"),
        (["--settings", settings], "[sensors] gyro = 7 must be within 0 to 1"),
        (["--out", tmp_path / "f.ulg"], "PX4's log is written beside the CSV as f.ulg"),
        (["-I", "99"], "instance 99 must be within 0 to 40"),
        (["-I", "10"], "instance 10 is not used: its MAVLink port 14540 + 10 is 14550, QGroundControl's"),
    ]
    inst = px4_instance(0)
    for extra, words in cases:
        args = ["--mission", "circuit", "--fmu", fmu_path, "--out", tmp_path / "f.csv", "-I", inst, *extra]
        r = run_cli(*args, timeout=60)
        assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, (extra, r.stderr)
    assert not (tmp_path / "f.csv").exists()
    assert_nothing_left(inst)


def test_another_systems_messages_on_the_link_s_port_are_not_taken_for_px4_s(tmp_path: Path) -> None:
    """Every PX4 of instance > 9 sends its onboard link to 14549 until a bridge speaks to it (instance 9's
    port), and every PX4's ground-station link to 14550: what another system says is not this PX4's state."""
    from pymavlink.dialects.v20 import common as mav

    from tailsitter_fmu.sitl.mavlink import Link
    from tailsitter_fmu.sitl.px4 import ONBOARD_PORT, ONBOARD_REMOTE
    from tailsitter_fmu.sitl.px4_flight import dialect

    inst = px4_instance(0)
    link = Link(ONBOARD_REMOTE + inst, lambda: 0.0, lambda: True, dialect=dialect(inst), udp=True,
                peer=ONBOARD_PORT + inst)
    own, other = mav.MAVLink(None, srcSystem=inst + 1, srcComponent=1), mav.MAVLink(None, srcSystem=40, srcComponent=1)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for m, enc in ((own, own.extended_sys_state_encode(mav.MAV_VTOL_STATE_MC, mav.MAV_LANDED_STATE_ON_GROUND)),
                           (other, other.extended_sys_state_encode(mav.MAV_VTOL_STATE_FW, mav.MAV_LANDED_STATE_IN_AIR)),
                           (other, other.statustext_encode(mav.MAV_SEVERITY_INFO, b"another PX4")),
                           (other, other.mission_ack_encode(255, 0, mav.MAV_MISSION_ERROR)),
                           (own, own.heartbeat_encode(mav.MAV_TYPE_VTOL_DUOROTOR, mav.MAV_AUTOPILOT_PX4,
                                                      0, 0, 0))):   # (last: one datagram socket keeps the order)
                s.sendto(enc.pack(m), ("127.0.0.1", ONBOARD_REMOTE + inst))
        link.wait(lambda st: st.heartbeats > 0, "the heartbeat", 10.0)
        assert link.state.vtol_state == mav.MAV_VTOL_STATE_MC and link.state.texts == [] and link._mission == []
    finally:
        link.close()


@pytest.mark.requires_px4   # (the build is found before the ports are looked at)
def test_a_port_in_use_is_refused_naming_the_instance(tmp_path: Path, fmu_path: Path) -> None:
    inst = px4_instance(1)
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind(("127.0.0.1", SIM_PORT + inst))
    s.listen(1)
    try:
        r = run_cli("--mission", "circuit", "--fmu", fmu_path, "--out", tmp_path / "f.csv", "-I", inst, timeout=60)
    finally:
        s.close()
    assert r.returncode == 2 and f"TCP port {SIM_PORT + inst}" in r.stderr and "pick another instance" in r.stderr


def test_a_px4_that_does_not_start_is_named_with_what_it_printed(tmp_path: Path, fmu_path: Path) -> None:
    b = fake_build(tmp_path, """
        import sys
        print("ERROR [px4] a stand-in that cannot start", flush=True)
        sys.exit(3)
        """)
    inst = px4_instance(2)
    r = run_cli("--mission", "circuit", "--px4", b, "--fmu", fmu_path, "--out", tmp_path / "f.csv", "-I", inst,
                "--startup-timeout", "20")
    assert r.returncode == 1 and "PX4 (px4) stopped (exit status 3)" in r.stderr, r.stderr
    assert "a stand-in that cannot start" in r.stderr
    assert_nothing_left(inst)


def test_a_px4_that_never_connects_is_a_bounded_wait(tmp_path: Path, fmu_path: Path) -> None:
    b = fake_build(tmp_path, """
        import signal, time
        signal.signal(signal.SIGTERM, signal.SIG_IGN)   # PX4 ignores SIGTERM while it waits for a simulator
        time.sleep(600)
        """)
    inst = px4_instance(3)
    t0 = time.monotonic()
    r = run_cli("--mission", "circuit", "--px4", b, "--fmu", fmu_path, "--out", tmp_path / "f.csv", "-I", inst,
                "--startup-timeout", "4")
    assert r.returncode == 1 and "PX4 did not connect to the bridge within 4 s" in r.stderr, r.stderr
    assert time.monotonic() - t0 < 60
    assert_nothing_left(inst)


@pytest.mark.requires_px4
@pytest.mark.parametrize("how", ["killed", "frozen"])
def test_the_real_px4_killed_or_frozen_mid_flight_ends_the_run_with_the_flight_kept(tmp_path: Path, fmu_path: Path,
                                                                                   how: str) -> None:
    inst = px4_instance(4 if how == "killed" else 5)
    out = tmp_path / "f.csv"
    p = subprocess.Popen([*CLI, "--mission", "circuit", "--fmu", str(fmu_path), "--out", str(out), "-I", str(inst),
                          "--packet-timeout", "3"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = ""
        deadline = time.monotonic() + 240
        while "mission of" not in line:   # PX4 flies the mission: then it is hit
            line = p.stdout.readline()
            assert line or p.poll() is None, p.stderr.read()
            assert time.monotonic() < deadline
        time.sleep(1.0)
        pids = px4_pids(inst)
        assert pids, "no PX4 process of the instance"
        for pid in pids:
            os.kill(pid, signal.SIGKILL if how == "killed" else signal.SIGSTOP)
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 1
    if how == "killed":
        assert "PX4 (px4) stopped (killed by signal 9)" in stderr or "PX4 closed its connection" in stderr, stderr
    else:
        assert "PX4 did not answer the HIL_SENSOR of t =" in stderr and "within 3 s" in stderr, stderr
    r = read_result(out)                      # the flight up to the fault, complete
    assert r["time"][-1] > 5.0 and f"wrote {out}" in stdout
    assert_nothing_left(inst)


@pytest.mark.requires_px4
def test_elevons_wired_backwards_crash_and_the_command_says_so(tmp_path: Path, fmu_path: Path) -> None:
    from tailsitter_fmu.sitl.flight import data_file

    mix = tmp_path / "reversed.toml"
    mix.write_text(data_file("mavion-px4-mixer.toml").read_text().replace("sign = -1", "sign = 1"))
    inst = px4_instance(6)
    r = run_cli("--mission", "circuit", "--mixer", mix, "--fmu", fmu_path, "--out", tmp_path / "crash.csv",
                "-I", inst)
    assert r.returncode == 1 and "the vehicle crashed at t =" in r.stderr, r.stdout + r.stderr
    assert (tmp_path / "crash.ulg").stat().st_size > 10_000          # PX4's own log of it, kept
    assert_nothing_left(inst)
