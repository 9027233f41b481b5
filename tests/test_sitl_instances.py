"""SITL instance numbers claimed per process (tailsitter_fmu/sitl/instances.py): two claims never share
a number, a number whose port is in use is passed over, a released or dead process's claim is free again."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from tailsitter_fmu.sitl.instances import TCP, UDP, NoFreeInstance, claim

KIND = "selftest"   # lock files of their own: never an autopilot's


def _ports(base: int):  # type: ignore[no-untyped-def]
    return lambda n: [(base + 2 * n, TCP), (base + 2 * n + 1, UDP)]


def _free_base() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1] // 2 * 2 - 100 if s.getsockname()[1] > 20000 else 40000


def test_two_claims_take_two_numbers_and_a_release_frees_one() -> None:
    ports = _ports(_free_base())
    a = claim(KIND, ports, first=3, last=9)
    b = claim(KIND, ports, first=3, last=9)
    try:
        assert a.number != b.number and {a.number, b.number} <= set(range(3, 10))
        n = a.number
        a.release()
        c = claim(KIND, ports, first=n, last=n)
        assert c.number == n
        c.release()
    finally:
        a.release()
        b.release()


def test_a_number_whose_port_is_bound_is_passed_over() -> None:
    base = _free_base()
    ports = _ports(base)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", base + 2 * 20 + 1))     # instance 20's UDP port
        with claim(KIND, ports, first=20, last=21) as c:
            assert c.number == 21
        with pytest.raises(NoFreeInstance, match="no free selftest SITL instance from 20 to 20"):
            claim(KIND, ports, first=20, last=20)


def test_another_process_s_claim_is_respected_and_dies_with_it() -> None:
    ports = _ports(_free_base())
    code = ("import sys, time; from tailsitter_fmu.sitl.instances import claim, TCP, UDP\n"
            f"c = claim({KIND!r}, lambda n: [], first=30, last=30); print(c.number, flush=True); time.sleep(60)")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout is not None and p.stdout.readline().strip() == "30"
        with claim(KIND, ports, first=30, last=31) as c:
            assert c.number == 31
    finally:
        p.kill()
        p.wait()
    with claim(KIND, ports, first=30, last=31) as c:       # the kernel dropped the dead process's lock
        assert c.number == 30
