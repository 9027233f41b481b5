"""Ground contact (ground_contact = 1): the vehicle standing on its tail with the motors off is an
equilibrium (and a stable one), a drop from 1 m settles without penetrating more than 1 cm, friction
stops a sliding vehicle, and a start below the ground is refused.

The contact: four points at the trailing edge (ac_offset - 3/4 chord along b1), the wing tips (+-span/2
along b2) and the tail fins (+-fin_height along b3); each below the plane ground_d pushes with the
Hunt-Crossley force d (k + c d') >= 0 and rubs with mu N v_t / sqrt(|v_t|^2 + v_s^2).  At rest each
carries m g / 4: the static sinkage is m g / (4 k) = 1.07 mm."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from tailsitter_fmu.parameters import (ParameterError, check, contact_points, default_parameters, hover_omega,
                                       initial_penetration, standing_pos_d)
from tailsitter_fmu.simulation import FMUError, Instance, simulate

P = default_parameters()
SINK = P["mass"] * P["g"] / (4 * P["ground_stiffness"])
STAND = standing_pos_d(P) + SINK
REC = ["pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "p", "q", "r", "quat_w", "quat_x", "quat_y", "quat_z",
       "ground_force", "ground_clearance", "der(u)", "der(v)", "der(w)", "der(p)", "der(q)", "der(r)"]
SOLVERS = {"DOPRI5": {}, "RK4": {"solver": 1}}


def tilt(r: np.ndarray) -> np.ndarray:
    up = -2.0 * (r["quat_x"] * r["quat_z"] - r["quat_w"] * r["quat_y"])
    return np.degrees(np.arccos(np.clip(up, -1.0, 1.0)))


def test_the_contact_points_come_from_the_geometry() -> None:
    pts = contact_points(P)
    x_te = P["ac_offset"] - 0.75 * P["chord"]
    assert x_te == pytest.approx(-0.1785)   # 0.85 c behind the CG (CG at 0.15 c, AC at 0.25 c)
    assert np.allclose(pts[:, 0], x_te) and np.allclose(np.abs(pts[:2, 1]), P["span"] / 2)
    assert np.allclose(np.abs(pts[2:, 2]), P["fin_height"])
    assert np.allclose(initial_penetration({**P, "pos_d0": STAND}), SINK)


@pytest.mark.parametrize("solver", SOLVERS)
def test_standing_on_the_tail_with_the_motors_off_is_an_equilibrium(solver, unpacked) -> None:
    r = simulate(unpacked, 10.0, 0.01, params=dict(ground_contact=1, pos_d0=STAND, **SOLVERS[solver]), record=REC,
                 tolerance=1e-12 if solver == "DOPRI5" else None)
    d0 = max(abs(r[n][0]) for n in REC if n.startswith("der("))
    assert d0 < 1e-11                             # zero derivatives at the start (the sinkage's round-off)
    assert r["ground_force"][0] == pytest.approx(P["mass"] * P["g"], rel=1e-12)
    assert r["ground_clearance"][0] == pytest.approx(-SINK, rel=1e-12)
    drift = max(np.max(np.abs(r[n] - r[n][0])) for n in ("pos_n", "pos_e", "pos_d"))
    assert drift < 1e-9, drift                                          # m, over 10 s
    assert tilt(r).max() < 1e-6                                          # deg


def test_standing_with_the_default_tolerance_creeps_by_no_more_than_the_tolerance(unpacked) -> None:
    """DOPRI5 (explicit) at tolerance 1e-6 on a stiff contact: the steps it accepts at first are beyond its
    stability limit, and the error control keeps the motion at the tolerance's level (docs/model.md)."""
    r = simulate(unpacked, 5.0, 0.01, params=dict(ground_contact=1, pos_d0=STAND), record=REC)
    assert max(np.max(np.abs(r[n] - r[n][0])) for n in ("pos_n", "pos_e", "pos_d")) < 1e-6
    assert max(np.max(np.abs(r[n])) for n in ("p", "q", "r")) < 1e-5
    assert tilt(r).max() < 1e-3


def test_a_small_tilt_rocks_back_onto_the_tail(unpacked) -> None:
    """Stable: released 3 deg off the vertical, it falls back and settles upright."""
    pitch = math.radians(87.0)
    p = {**P, "pitch0": pitch, "pos_d0": 0.0}
    p["pos_d0"] = -float(initial_penetration(p).max()) + SINK          # the lowest point just touching
    r = simulate(unpacked, 4.0, 0.01, params=dict(ground_contact=1, pitch0=pitch, pos_d0=p["pos_d0"]), record=REC,
                 tolerance=1e-9)
    assert tilt(r)[0] == pytest.approx(3.0, abs=1e-9)
    assert tilt(r)[-1] < 0.05 and np.max(np.abs(r["q"][-50:])) < 1e-3
    assert r["ground_force"][-1] == pytest.approx(P["mass"] * P["g"], rel=1e-4)


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_one_metre_drop_settles_without_penetrating_more_than_a_centimetre(solver, unpacked) -> None:
    r = simulate(unpacked, 3.0, 0.005, params=dict(ground_contact=1, pos_d0=standing_pos_d(P) - 1.0,
                                                   **SOLVERS[solver]), record=REC)
    touch = int(np.argmax(r["ground_force"] > 0))
    # 4.43 m/s at impact (less the drag of the tail-first fall and at most one sample of g)
    assert r["vel_d"].max() == pytest.approx(math.sqrt(2 * P["g"] * 1.0), rel=0.03)
    assert -r["ground_clearance"].min() < 0.01                                 # stated: at most 1 cm
    assert r["ground_clearance"][touch:].max() < 1e-3                          # no bounce off the ground
    assert r["pos_d"][-1] == pytest.approx(STAND, abs=1e-6)                    # settled at the static sinkage
    assert abs(r["vel_d"][-1]) < 1e-5 and tilt(r).max() < 0.5 and tilt(r)[-1] < 0.01   # (RK4 rocks it a little)


def test_the_drop_in_model_exchange_with_cvode(fmu_path, unpacked) -> None:
    """Smooth enough for an ME importer's BDF integrator (no event indicators): the same drop."""
    sv = dict(ground_contact=1, pos_d0=standing_pos_d(P) - 1.0)
    me = simulate_fmu(str(fmu_path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8,
                      stop_time=1.5, output_interval=0.005, start_values=sv, output=["pos_d", "ground_clearance"])
    cs = simulate(unpacked, 1.5, 0.005, params=sv, record=["pos_d", "ground_clearance"], tolerance=1e-10)
    assert -me["ground_clearance"].min() < 0.01
    assert np.max(np.abs(me["pos_d"] - cs["pos_d"])) < 1e-4
    assert me["pos_d"][-1] == pytest.approx(STAND, abs=1e-5)


def test_friction_stops_a_sliding_vehicle(unpacked) -> None:
    """Standing, sliding at 0.2 m/s along the belly: Coulomb friction (mu g = 4.9 m/s^2) stops the tail within
    v^2 / (2 mu g) = 4 mm; the body tips forward over it and rocks back, and it comes to rest upright.
    Without friction (mu = 0) it slides on."""
    r = simulate(unpacked, 1.0, 0.005, params=dict(ground_contact=1, pos_d0=STAND, w0=0.2), record=REC,
                 tolerance=1e-9)
    v = np.hypot(r["vel_n"], r["vel_e"])
    assert 0.002 < np.max(np.abs(r["pos_n"])) < 0.01
    assert v[-1] < 1e-3 and tilt(r)[-1] < 0.5 and tilt(r).max() < 3.0
    free = simulate(unpacked, 1.0, 0.005, params=dict(ground_contact=1, pos_d0=STAND, w0=0.2, ground_friction=0.0),
                    record=["pos_n"], tolerance=1e-9)
    assert free["pos_n"][-1] > 0.15   # (0.186 m: only the aerodynamic drag of the belly, 0.03 m/s^2, slows it)


def test_without_the_ground_nothing_touches(unpacked) -> None:
    r = simulate(unpacked, 0.5, 0.01, params=dict(pos_d0=0.0), record=REC)   # the default: falls through
    assert np.all(r["ground_force"] == 0.0) and r["ground_clearance"][-1] < -1.0


@pytest.mark.parametrize("pos_d0,ok", [(0.0, False), (standing_pos_d(P) + 0.049, True),
                                       (standing_pos_d(P) + 0.051, False)])
def test_a_start_below_the_ground_is_refused_naming_it(pos_d0, ok, unpacked) -> None:
    p = {**P, "ground_contact": 1, "pos_d0": pos_d0}
    try:
        check(p)
        py_ok = True
    except ParameterError as e:
        py_ok = False
        assert "ground_contact = 1" in str(e) and "below the ground" in str(e)
    try:
        Instance(unpacked, params=dict(ground_contact=1, pos_d0=pos_d0)).close()
        fmu_ok = True
    except FMUError as e:
        fmu_ok = False
        assert "ground_contact = 1" in str(e) and "below the ground" in str(e)
    assert py_ok == fmu_ok == ok


def test_hovering_just_above_the_ground_feels_nothing(unpacked) -> None:
    """The contact starts at the plane: 1 mm above it, the hover is the paper's."""
    sv = dict(omega1=-hover_omega(P), omega2=hover_omega(P))
    a = simulate(unpacked, 1.0, 0.01, params=dict(ground_contact=1, pos_d0=standing_pos_d(P) - 1e-3, **sv),
                 record=["pos_d", "ground_force"])
    b = simulate(unpacked, 1.0, 0.01, params=dict(pos_d0=standing_pos_d(P) - 1e-3, **sv), record=["pos_d"])
    assert np.all(a["ground_force"] == 0.0) and np.array_equal(a["pos_d"], b["pos_d"])
