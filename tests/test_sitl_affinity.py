"""Pinning a lockstep pair to one core (tailsitter_fmu/sitl/affinity.py): cores are claimed like SITL
instances (two claims never share one, a released one is free again, none left is None, not an error);
pinning a process pins every thread it has and every thread it starts afterwards; a flight asked for a
core this process may not use is refused before anything starts, naming it."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tailsitter_fmu.sitl import affinity
from tailsitter_fmu.sitl.flight import Config, SitlError, prepare

KIND = "selftest-core"   # lock files of their own: never a flight's

pytestmark = pytest.mark.skipif(not affinity.available(), reason="no sched_setaffinity on this platform")


def test_claims_take_every_core_once_then_none_and_a_release_frees_one() -> None:
    cores = affinity.cores()
    claims = [affinity.claim_core(KIND) for _ in cores]
    try:
        assert all(c is not None for c in claims)
        assert sorted(c.number for c in claims) == cores            # each core once
        assert affinity.claim_core(KIND) is None                    # none left: not pinned, not an error
        n = claims[0].number
        claims[0].release()
        again = affinity.claim_core(KIND)
        assert again is not None and again.number == n
        again.release()
    finally:
        for c in claims:
            c.release()


def _allowed(pid: int) -> dict[int, str]:
    out = {}
    for t in Path(f"/proc/{pid}/task").iterdir():
        for line in (t / "status").read_text().splitlines():
            if line.startswith("Cpus_allowed_list:"):
                out[int(t.name)] = line.split(":", 1)[1].strip()
    return out


CHILD = """
import sys, threading, time
def sleeper(): time.sleep(60)
for _ in range(3): threading.Thread(target=sleeper, daemon=True).start()
print("ready", flush=True)
sys.stdin.readline()                     # pinned now: start two more
for _ in range(2): threading.Thread(target=sleeper, daemon=True).start()
print("more", flush=True)
time.sleep(60)
"""


def test_pinning_a_process_pins_its_threads_and_those_it_starts_later() -> None:
    core = affinity.cores()[-1]
    p = subprocess.Popen([sys.executable, "-c", CHILD], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        before = _allowed(p.pid)
        assert len(before) == 4
        affinity.pin_process(p.pid, core)
        assert set(_allowed(p.pid).values()) == {str(core)}
        p.stdin.write("go\n")
        p.stdin.flush()
        assert p.stdout.readline().strip() == "more"
        after = _allowed(p.pid)
        assert len(after) == 6 and set(after.values()) == {str(core)}
    finally:
        p.kill()
        p.wait()


def test_pinning_a_thread_of_this_process_moves_only_that_thread() -> None:
    import threading

    core = affinity.cores()[0]
    tid: list[int] = []
    go = threading.Event()

    def body() -> None:
        tid.append(threading.get_native_id())
        go.wait(10)

    t = threading.Thread(target=body)
    t.start()
    try:
        deadline = time.monotonic() + 10
        while not tid and time.monotonic() < deadline:
            time.sleep(0.01)
        affinity.pin_thread(tid[0], core)
        allowed = _allowed(os.getpid())
        assert allowed[tid[0]] == str(core)
        main = threading.get_native_id()
        assert allowed[main] != str(core) or len(affinity.cores()) == 1
    finally:
        go.set()
        t.join()


@pytest.mark.parametrize("cpu", [999, -1, True, "fast"])
def test_a_core_this_process_may_not_use_is_refused_by_name(fmu_path: Path, cpu) -> None:
    from tailsitter_fmu.fmu import loop_library

    with pytest.raises(SitlError, match=f"cpu {cpu!r} is not a core this process may run on"):
        prepare(Config(fmu=fmu_path, loop_library=loop_library(), attach=True, cpu=cpu))
