"""Physics of the C model, checked through FMI calls only, against the theorems of the paper."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from tailsitter_fmu.parameters import default_parameters, hover_omega, phi_model
from tailsitter_fmu.simulation import Instance, simulate
from tailsitter_fmu.variables import OUTPUTS

P = default_parameters()


def kinetic_energy(r: np.ndarray) -> np.ndarray:
    """V of Eq. 26 (J is diagonal for the MAVion)."""
    return (0.5 * P["mass"] * (r["u"] ** 2 + r["v"] ** 2 + r["w"] ** 2)
            + 0.5 * (P["Jxx"] * r["p"] ** 2 + P["Jyy"] * r["q"] ** 2 + P["Jzz"] * r["r"] ** 2))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_theorem_III_1_dissipative_aerodynamics(unpacked, seed: int) -> None:
    """g = 0, propellers off, phi > 0: V never increases along the flight and tends to zero.

    dV/dt = -(1/2) rho S eta eta^T C Phi C eta < 0 (Eq. 29) for Phi > 0, so V is non-increasing at every
    sample (up to the integration tolerance) and decays; with quadratic drag the decay is like 1/t.
    """
    rng = np.random.default_rng(seed)
    v = rng.normal(size=3) * 5.0
    w = rng.normal(size=3) * 3.0
    init = dict(g=0.0, u0=v[0], v0=v[1], w0=v[2], p0=w[0], q0=w[1], r0=w[2], roll0=rng.uniform(-3, 3),
                pitch0=rng.uniform(-1.5, 1.5), yaw0=rng.uniform(-3, 3))
    r = simulate(unpacked, 120.0, 0.05, params=init, record=["u", "v", "w", "p", "q", "r"], tolerance=1e-10)
    ke = kinetic_energy(r)
    assert np.all(np.diff(ke) <= 1e-9 * ke[0]), "kinetic energy increased"
    assert ke[-1] < 0.05 * ke[0]
    # The decay is not an artefact of one axis: the rates die out too.
    assert np.max(np.abs([r["p"][-1], r["q"][-1], r["r"][-1]])) < 0.05 * max(1.0, np.max(np.abs(w)))


def test_theorem_III_1_needs_pd_phi_and_phi_positive(unpacked) -> None:
    """Negative control: a pure spin at zero airspeed is damped only through the phi term of Eq. 17."""
    r_small = simulate(unpacked, 20.0, 0.1, params=dict(g=0.0, p0=5.0, phi=1e-8), record=["p"])
    r_def = simulate(unpacked, 20.0, 0.1, params=dict(g=0.0, p0=5.0), record=["p"])
    assert r_small["p"][-1] > 4.95, "with phi -> 0 the spin would barely decay"
    assert r_def["p"][-1] < 0.8 * 5.0


def terminal_speed() -> float:
    """Lemma III.1: v0 = sqrt(2 m g / (rho S ||Phi_fv b1||)) with ker(Phi_mv) = span(b1)."""
    pm = phi_model(P)
    assert np.allclose(pm.Phi_mv @ np.array([1.0, 0.0, 0.0]), 0.0)
    return math.sqrt(2 * P["mass"] * P["g"] / (P["rho"] * P["wing_area"] * np.linalg.norm(pm.Phi_fv[:, 0])))


def test_lemma_III_1_terminal_state_is_an_equilibrium(unpacked) -> None:
    v0 = terminal_speed()
    assert v0 == pytest.approx(28.20, abs=0.01)   # sqrt(2 m g / (rho S Cd0)) for the MAVion
    r = simulate(unpacked, 20.0, 0.1, params=dict(pitch0=-math.pi / 2, u0=v0),
                 record=["u", "v", "w", "p", "q", "r", "vel_d", "airspeed"])
    assert np.max(np.abs(r["u"] - v0)) < 1e-9 * v0
    assert np.max(np.abs(np.c_[r["v"], r["w"], r["p"], r["q"], r["r"]])) < 1e-9
    assert r["vel_d"][-1] == pytest.approx(v0, rel=1e-9)  # falling nose first, straight down


def test_lemma_III_1_nearby_state_converges(unpacked) -> None:
    v0 = terminal_speed()
    r = simulate(unpacked, 60.0, 0.1, params=dict(pitch0=-math.pi / 2 + 0.3, roll0=0.2, u0=0.7 * v0, w0=3.0,
                                                  p0=0.5, q0=1.0), record=["airspeed", "pitch", "p", "q", "r", "vel_d"])
    assert r["airspeed"][-1] == pytest.approx(v0, rel=1e-5)
    assert r["vel_d"][-1] == pytest.approx(v0, rel=1e-5)
    assert r["pitch"][-1] == pytest.approx(-math.pi / 2, abs=1e-3)
    assert np.max(np.abs([r["p"][-1], r["q"][-1], r["r"][-1]])) < 1e-4


def test_hover_equilibrium(unpacked) -> None:
    """Pitch 90 deg, delta = 0, omega1 = -omega2 = -hover speed: nothing moves."""
    wh = hover_omega(P)
    assert wh == pytest.approx(715.65, abs=0.01)   # kf = 4.48e-6 with the propwash drag of Eq. 79
    r = simulate(unpacked, 10.0, 0.05, inputs=dict(omega1=-wh, omega2=wh), record=list(OUTPUTS))
    for n in ("pos_n", "pos_e", "pos_d", "u", "v", "w", "p", "q", "r", "F_y", "F_z", "M_x", "M_y", "M_z"):
        assert np.max(np.abs(r[n])) < 1e-9, n
    assert np.allclose(r["pitch"], math.pi / 2, atol=1e-9)
    assert np.allclose(r["F_x"], P["mass"] * P["g"], rtol=1e-12)


def test_hover_thrust_surplus_gives_the_predicted_climb(unpacked) -> None:
    """Negative control of the hover test and a check of Eqs. 79 and 93: 1 % more speed climbs at
    a = 2 kf (w^2 - wh^2) (1 - (S_wet/2)/(2 Sp) Cd0) / m, exactly, before drag builds up."""
    wh = hover_omega(P)
    w = 1.01 * wh
    sp = math.pi * P["prop_radius"] ** 2
    a = 2 * P["kf"] * (w**2 - wh**2) * (1 - 0.5 * P["wing_area"] / (2 * sp) * P["Cd0"]) / P["mass"]
    r = simulate(unpacked, 0.2, 0.01, inputs=dict(omega1=-w, omega2=w), record=["pos_d"], tolerance=1e-12)
    assert -r["pos_d"][-1] == pytest.approx(0.5 * a * 0.2**2, rel=1e-3)


def mirrored(name: str) -> float:
    """Sign of an output under the reflection b2 -> -b2 (east -> -east at zero yaw)."""
    return -1.0 if name in {"pos_e", "vel_e", "v", "p", "r", "roll", "yaw", "beta", "F_y", "M_x", "M_z",
                            "quat_x", "quat_z", "omega1_cmd", "omega2_cmd", "omega1_act", "omega2_act", "accel_y",
                            "gyro_x", "gyro_z", "angacc_x", "angacc_z"} else 1.0


def test_mirror_symmetry_of_left_and_right_inputs(unpacked) -> None:
    """Swapping the sides (omega1' = -omega2, omega2' = -omega1, delta1' = delta2, delta2' = delta1,
    wind_e' = -wind_e) mirrors the whole flight across the b1-b3 plane."""
    wh = hover_omega(P)

    def inputs(t: float, _: dict) -> dict:
        return dict(omega1=-wh * (1.0 + 0.03 * math.sin(3 * t)), omega2=wh * (1.0 - 0.02 * math.cos(2 * t)),
                    delta1=0.2 * math.sin(t), delta2=-0.1 + 0.05 * t, wind_n=2.0, wind_e=1.5, wind_d=-0.5)

    def mirror_inputs(t: float, o: dict) -> dict:
        u = inputs(t, o)
        return dict(omega1=-u["omega2"], omega2=-u["omega1"], delta1=u["delta2"], delta2=u["delta1"],
                    wind_n=u["wind_n"], wind_e=-u["wind_e"], wind_d=u["wind_d"])

    init = dict(pitch0=1.2, u0=3.0, w0=1.0, v0=0.5, p0=0.2, r0=-0.1, roll0=0.1)
    minit = dict(init, v0=-0.5, p0=-0.2, r0=0.1, roll0=-0.1)
    rec = [n for n in OUTPUTS if n not in ("alpha",)]
    a = simulate(unpacked, 3.0, 0.01, params=init, inputs=inputs, record=rec, tolerance=1e-10)
    b = simulate(unpacked, 3.0, 0.01, params=minit, inputs=mirror_inputs, record=rec, tolerance=1e-10)
    assert np.max(np.abs(a["pos_e"])) > 0.1, "the test flight must be asymmetric to mean anything"
    partner = {"thrust1": "thrust2", "thrust2": "thrust1"}   # left and right swap
    for a1, a2 in (("omega1", "omega2"), ("delta1", "delta2")):
        for kind in ("cmd", "act"):
            partner[f"{a1}_{kind}"], partner[f"{a2}_{kind}"] = f"{a2}_{kind}", f"{a1}_{kind}"
    for n in rec:
        scale = max(1.0, np.max(np.abs(a[n])))
        assert np.max(np.abs(b[partner.get(n, n)] - mirrored(n) * a[n])) < 1e-6 * scale, n


def test_360_degree_sweep_stays_finite(unpacked) -> None:
    """Every airspeed direction (backwards, sideways, vertical descent, zero) at every attitude
    (inverted, vertical, knife edge), with and without wind and thrust: finite outputs everywhere."""
    dirs = [(0, 0, 0)] + [(a, b, c) for a, b, c in itertools.product((-1, 0, 1), repeat=3) if (a, b, c) != (0, 0, 0)]
    attitudes = [(0, 0, 0), (math.pi, 0, 0), (0, math.pi / 2, 0), (0, -math.pi / 2, 0), (math.pi / 2, 0.3, 1.0),
                 (0, math.pi / 2, math.pi)]
    wh = hover_omega(P)
    n_cases = 0
    for (du, dv, dw), (ro, pi_, ya), wind, om in itertools.product(dirs, attitudes, (0.0, 6.0), (0.0, wh)):
        params = dict(u0=12 * du, v0=12 * dv, w0=12 * dw, roll0=ro, pitch0=pi_, yaw0=ya, q0=0.5 * dw)
        inst = Instance(unpacked, params=params)
        try:
            inst.set(omega1=-om, omega2=om, delta1=0.3, delta2=-0.3, wind_n=wind, wind_d=-wind / 2)
            first = inst.get(OUTPUTS)
            for _ in range(5):
                inst.step(0.1)
            last = inst.get(OUTPUTS)
        finally:
            inst.close()
        assert np.isfinite(first).all() and np.isfinite(last).all(), params
        n_cases += 1
    assert n_cases == 27 * 6 * 2 * 2


def test_static_coefficients_follow_the_elliptic_polar_of_eq_54(unpacked) -> None:
    """Props off, no rotation: the force over 360 deg of angle of attack is Eq. 54 (Cd, Cl on an ellipse)."""
    pm = phi_model(P)
    f11, f33 = pm.Phi_fv[0, 0], pm.Phi_fv[2, 2]
    V = 10.0
    qS = 0.5 * P["rho"] * V**2 * P["wing_area"]
    for a_deg in range(0, 360, 15):
        a = math.radians(a_deg)
        inst = Instance(unpacked, params=dict(g=0.0, pitch0=0.0, u0=V * math.cos(a), w0=V * math.sin(a)))
        try:
            o = inst.get_dict(["F_x", "F_z", "alpha", "airspeed"])
        finally:
            inst.close()
        # wind axes: drag opposite the velocity, lift perpendicular (Eq. 49 with beta = 0)
        drag = -(o["F_x"] * math.cos(a) + o["F_z"] * math.sin(a)) / qS
        lift = (o["F_x"] * math.sin(a) - o["F_z"] * math.cos(a)) / qS
        cd = 0.5 * (f11 - f33) * math.cos(2 * a) + 0.5 * (f33 + f11)     # Eq. 54
        cl = 0.5 * (f33 - f11) * math.sin(2 * a)
        assert drag == pytest.approx(cd, abs=1e-9) and lift == pytest.approx(cl, abs=1e-9), a_deg
        assert drag > 0   # Lemma IV.1
        assert o["airspeed"] == pytest.approx(V)
        assert math.cos(o["alpha"] - a) == pytest.approx(1.0)
    # stall beyond 45 deg with Cl = pi (Sec. IV.C)
    assert 0.5 * (f33 - f11) == pytest.approx(math.pi)


def test_wind_is_air_relative(unpacked) -> None:
    """A vehicle at rest in a 10 m/s headwind feels exactly what one flying at 10 m/s in still air feels."""
    a = Instance(unpacked, params=dict(pitch0=0.3))
    b = Instance(unpacked, params=dict(pitch0=0.3, u0=10 * math.cos(0.3), w0=10 * math.sin(0.3)))
    try:
        a.set(wind_n=-10.0, omega1=-400, omega2=400, delta1=0.1, delta2=0.1)
        b.set(omega1=-400, omega2=400, delta1=0.1, delta2=0.1)
        names = ["F_x", "F_y", "F_z", "M_x", "M_y", "M_z", "airspeed", "alpha", "beta"]
        np.testing.assert_allclose(a.get(names), b.get(names), rtol=1e-12, atol=1e-12)
    finally:
        a.close()
        b.close()


def _energy_balance(unpacked, h: float, T: float = 2.0) -> tuple[float, float]:
    """(Delta E, work of the aerodynamic and propulsive wrench) over a manoeuvre sampled at h.

    E = 1/2 m |v|^2 + 1/2 w^T J w - m g pos_d, and Eq. 99 gives dE/dt = F . v + M . w exactly (the
    gyroscopic torque does no work, gravity is in E). The work is integrated by the trapezoidal rule
    over each communication step with the inputs of that step on both ends.
    """
    names = ["u", "v", "w", "p", "q", "r", "pos_d", "F_x", "F_y", "F_z", "M_x", "M_y", "M_z"]
    wh = hover_omega(P)

    def energy(y):
        return (0.5 * P["mass"] * (y[0] ** 2 + y[1] ** 2 + y[2] ** 2)
                + 0.5 * (P["Jxx"] * y[3] ** 2 + P["Jyy"] * y[4] ** 2 + P["Jzz"] * y[5] ** 2) - P["mass"] * P["g"] * y[6])

    def power(y):
        return y[7] * y[0] + y[8] * y[1] + y[9] * y[2] + y[10] * y[3] + y[11] * y[4] + y[12] * y[5]

    inst = Instance(unpacked, params=dict(pitch0=1.2, u0=3.0, w0=0.5, q0=0.3), tolerance=1e-12)
    try:
        e0 = None
        work = 0.0
        for k in range(int(round(T / h))):
            t = k * h
            inst.set(omega1=-wh * (1.05 + 0.1 * math.sin(3 * t)), omega2=wh * (1.0 - 0.05 * math.sin(2 * t)),
                     delta1=0.2 * math.sin(2 * t), delta2=-0.1 + 0.2 * math.cos(t), wind_n=3 * math.sin(t), wind_e=1.0)
            y0 = inst.get(names)
            if e0 is None:
                e0 = energy(y0)
            inst.step(h)
            y1 = inst.get(names)
            work += 0.5 * h * (power(y0) + power(y1))
        return energy(y1) - e0, work
    finally:
        inst.close()


def test_energy_balance_of_the_6dof_equations(unpacked) -> None:
    """Conservation: the change of mechanical energy equals the work of F and M (Eq. 99), with a
    trapezoidal error that falls like h^2."""
    d1, w1 = _energy_balance(unpacked, 0.004)
    d2, w2 = _energy_balance(unpacked, 0.002)
    assert abs(w2) > 1.0, "the manoeuvre must exchange energy for the test to mean anything"
    e1, e2 = abs(d1 - w1), abs(d2 - w2)
    assert e2 < 1e-4 * abs(w2)
    assert e1 / e2 > 3.0   # second order: 4 when h halves
