"""Several instances of the FMU alive at once, interleaved, and stepping in parallel threads (FMPy
FMU2Slave instances from one extracted directory: one shared library, many instances) give bitwise
the same results as each run alone.  ctypes releases the GIL during the FMI calls, so the threads
really run the C code concurrently; any hidden global or static state in the FMU would show here."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from tailsitter_fmu.parameters import default_parameters, hover_omega
from tailsitter_fmu.simulation import Instance
from tailsitter_fmu.variables import OUTPUTS

WH = hover_omega(default_parameters())
H, N = 0.01, 150
CASES = [  # (solver, parameters, input phase) per instance: all different
    (0, {}, 0.0), (1, {"fixed_step": 0.002}, 0.7), (0, {"pitch0": 1.2, "mass": 0.5}, 1.3),
    (1, {"fixed_step": 0.001, "u0": 3.0}, 2.1), (0, {"yaw0": 0.4}, 2.9), (1, {"q0": 0.2}, 3.3),
]


def inputs(k: int, phase: float) -> dict[str, float]:
    t = k * H
    m = 1.0 + 0.03 * math.sin(2.0 * t + phase)
    return dict(omega1=-WH * m, omega2=WH * (1.0 + 0.02 * math.cos(3.0 * t + phase)),
                delta1=0.05 * math.sin(t + phase), delta2=-0.04 * math.sin(1.5 * t), wind_n=0.5 * phase)


class Run:
    """One instance and its recorded outputs, advanced a chunk of steps at a time."""

    def __init__(self, unpacked, case, name: str):
        solver, params, self.phase = case
        self.inst = Instance(unpacked, params=dict(params, solver=solver), tolerance=1e-8, name=name)
        self.k = 0
        self.rows = [self.inst.get(OUTPUTS)]

    def advance(self, n: int) -> None:
        for _ in range(n):
            self.inst.set(**inputs(self.k, self.phase))
            self.inst.step(H)
            self.k += 1
            self.rows.append(self.inst.get(OUTPUTS))

    def result(self) -> np.ndarray:
        self.inst.close()
        return np.array(self.rows)


@pytest.fixture(scope="module")
def alone(unpacked) -> list[np.ndarray]:
    out = []
    for i, case in enumerate(CASES):
        r = Run(unpacked, case, f"alone{i}")
        r.advance(N)
        out.append(r.result())
    return out


def assert_bitwise(results: list[np.ndarray], reference: list[np.ndarray]) -> None:
    for i, (a, b) in enumerate(zip(results, reference)):
        assert a.shape == b.shape and a.tobytes() == b.tobytes(), \
            f"instance {i}: max difference {np.max(np.abs(a - b))}"


def test_cases_really_differ(alone) -> None:
    finals = {r[-1].tobytes() for r in alone}
    assert len(finals) == len(CASES)
    assert all(np.isfinite(r).all() for r in alone)


def test_instances_alive_together_and_interleaved_match_runs_alone(unpacked, alone) -> None:
    runs = [Run(unpacked, case, f"interleaved{i}") for i, case in enumerate(CASES)]
    chunk = 7  # not a divisor of N: the instances drift out of phase
    while any(r.k < N for r in runs):
        for r in reversed(runs):
            r.advance(min(chunk, N - r.k))
    assert_bitwise([r.result() for r in runs], alone)


def test_instances_in_parallel_threads_match_runs_alone(unpacked, alone) -> None:
    for repeat in range(2):
        runs = [Run(unpacked, case, f"thread{repeat}_{i}") for i, case in enumerate(CASES)]
        barrier = threading.Barrier(len(runs))
        errors: list[BaseException] = []

        def work(r: Run) -> None:
            try:
                barrier.wait()
                for _ in range(N // 10):
                    r.advance(10)
            except BaseException as e:  # noqa: BLE001 - reported below
                errors.append(e)

        threads = [threading.Thread(target=work, args=(r,)) for r in runs]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
        assert not errors, errors
        assert_bitwise([r.result() for r in runs], alone)


def test_same_case_in_many_threads_is_bitwise_identical(unpacked) -> None:
    """Eight copies of one case at once: all results equal each other byte for byte."""
    runs = [Run(unpacked, CASES[3], f"same{i}") for i in range(8)]
    threads = [threading.Thread(target=r.advance, args=(N,)) for r in runs]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    results = [r.result() for r in runs]
    assert all(r.shape == (N + 1, len(OUTPUTS)) for r in results)
    assert len({r.tobytes() for r in results}) == 1
