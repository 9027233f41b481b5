"""The Python parameter checks (trim, scenarios, sweeps) and the FMU's (fmi2ExitInitializationMode)
accept and refuse exactly the same parameter sets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tailsitter_fmu.parameters import ParameterError, check, default_parameters
from tailsitter_fmu.simulation import FMUError, Instance
from tailsitter_fmu.variables import BY_NAME, PARAMETERS

P = default_parameters()
EDGE_CASES = [
    {"mass": 0.0}, {"mass": -1e-9}, {"rho": 0.0}, {"chord": -0.1}, {"span": 0.0}, {"wing_area": -1.0},
    {"prop_radius": 0.0}, {"kf": 0.0}, {"km": -1e-9}, {"km": 0.0}, {"Jpx": -1.0}, {"Jpn": 0.0}, {"g": -9.81},
    {"g": 0.0}, {"dry_area": 0.0882}, {"dry_area": 0.0883}, {"phi": 0.0}, {"omega_max": 0.0},
    {"delta_max": -0.1}, {"Cd0": -0.01}, {"Cd0": 1e-6}, {"Cy0": -0.1}, {"Cla": -7.0}, {"ac_offset": 0.0},
    {"ac_offset": 0.2}, {"ac_offset": -0.2}, {"phi_mw_q": 0.0625}, {"phi_mw_q": 0.06}, {"Jxy": 0.0036},
    {"Jxz": 0.001}, {"Jzz": 0.0}, {"u0": 1000.0}, {"u0": -1000.5}, {"q0": 1e4}, {"pos_d0": 2e9},
    {"solver": 2}, {"solver": 1}, {"fixed_step": 0.0}, {"max_step": -1.0}, {"default_tolerance": 0.0},
    # beyond the paper (issue 15)
    {"tau_omega": 0.0}, {"tau_omega": -0.01}, {"tau_delta": -1.0}, {"tau_delta": 1e-9}, {"delta_rate_max": 0.0},
    {"imu_x": 10.5}, {"imu_y": -11.0}, {"imu_z": 10.0}, {"ground_d": 2e9}, {"ground_d": -5.0},
    {"ground_stiffness": 0.0}, {"ground_damping": -1.0}, {"ground_damping": 0.0}, {"ground_friction": -0.1},
    {"ground_slip_speed": 0.0}, {"fin_height": -0.01}, {"fin_height": 0.0}, {"actuator_dynamics": 2},
    {"actuator_dynamics": 1}, {"ground_contact": -1}, {"ground_contact": 1},
    {"ground_contact": 1, "pos_d0": -0.1785}, {"ground_contact": 1, "pos_d0": -0.1285},
    {"ground_contact": 1, "pos_d0": -0.1284}, {"ground_contact": 1, "ground_d": 0.2, "pos_d0": 0.0},
]
BEYOND_THE_PAPER = {  # every new parameter, a value each check refuses, and what the message says
    "tau_omega": (-0.01, "must be > 0"), "tau_delta": (0.0, "must be > 0"), "delta_rate_max": (-6.0, "must be > 0"),
    "imu_x": (20.0, "beyond +-10 m"), "imu_y": (math.nan, "not finite"), "imu_z": (-12.0, "beyond +-10 m"),
    "ground_d": (math.inf, "not finite"), "ground_stiffness": (-1000.0, "must be > 0"),
    "ground_damping": (-1.0, "must be >= 0"), "ground_friction": (math.nan, "not finite"),
    "ground_slip_speed": (0.0, "must be > 0"), "fin_height": (-0.1, "must be >= 0"),
    "actuator_dynamics": (3, "must be 0 (off) or 1 (on)"), "ground_contact": (2, "must be 0 (off) or 1 (on)"),
}


def fmu_accepts(unpacked, overrides) -> bool:
    try:
        Instance(unpacked, params=overrides).close()
        return True
    except FMUError:
        return False


def python_accepts(overrides) -> bool:
    p = dict(P)
    p.update(overrides)
    try:
        check(p)
        return True
    except ParameterError:
        return False


@pytest.mark.parametrize("overrides", EDGE_CASES, ids=[",".join(f"{k}={v}" for k, v in c.items()) for c in EDGE_CASES])
def test_same_verdict_on_edge_cases(unpacked, overrides) -> None:
    assert python_accepts(overrides) == fmu_accepts(unpacked, overrides)


def test_same_verdict_on_random_vehicles(unpacked) -> None:
    rng = np.random.default_rng(42)
    names = [n for n in PARAMETERS if BY_NAME[n].type == "Real"]   # (the integer switches: edge cases)
    verdicts = []
    for _ in range(60):
        o = {n: P[n] * rng.choice([1.0, rng.uniform(-0.5, 3.0)]) + rng.choice([0.0, rng.normal(0, 0.01)])
             for n in rng.choice(names, size=4, replace=False)}
        a, b = python_accepts(o), fmu_accepts(unpacked, o)
        assert a == b, o
        verdicts.append(a)
    assert 5 < sum(verdicts) < 55, "the random cases must exercise both verdicts"


@pytest.mark.parametrize("name", sorted(BEYOND_THE_PAPER))
def test_bad_values_of_the_new_parameters_are_refused_with_a_message_naming_them(unpacked, name) -> None:
    """The C check at fmi2ExitInitializationMode (NaN and infinity already at fmi2SetReal) and the Python
    check both refuse, naming the parameter, and the instance is not used."""
    value, says = BEYOND_THE_PAPER[name]
    with pytest.raises(ParameterError, match=name) as py:
        check({**P, name: value})
    assert says in str(py.value) or "not finite" in str(py.value)
    with pytest.raises(FMUError) as fmu:
        Instance(unpacked, params={name: value}).close()
    msg = str(fmu.value)
    assert name in msg and (says in msg or "not a finite number" in msg), msg
