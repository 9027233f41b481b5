"""THE cross-check: every phi-trim point over the envelope is an equilibrium of the C model (FMU).

Each point is loaded into a fresh FMU instance as its initial state (pitch0 = theta,
u0 = V cos(theta), w0 = V sin(theta), zero rates) with inputs omega1 = -omega, omega2 = +omega,
delta1 = delta2 = delta.  Two independent checks:

1. At t = 0 the FMU's force output (aerodynamic + propulsive, no gravity) must cancel gravity and
   its moment output must vanish: |F + m g_b| <= 1e-9 m g, |M| <= 1e-9 m g c.  The trim points have
   residuals ~1e-13 of these scales in the Python model, so this only passes if the C model
   implements the same equations (a 1 % thrust error gives ~1e-2 m g).
2. One communication step h = 1e-3 s: the state must not move.  |du/h|, |dw/h| <= 1e-6 g and
   |dq/h| <= 1e-6 g / c (the angular acceleration a force error of 1e-6 m g at arm c produces about
   the inertia; with J_yy = 0.0036 and m c^2 = 0.019 this is conservative by ~5x), |d pitch| <= 1e-9.
   For comparison a 1 % thrust error gives |du/h| ~ 1e-2 g, four orders above the bound.

A negative control (omega * 1.01) runs the same checks and must fail both, so the test cannot pass
trivially (e.g. if inputs were ignored or outputs frozen).
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from tailsitter_fmu.parameters import check, default_parameters, with_overrides  # noqa: E402
from tailsitter_fmu.variables import VEHICLE_PARAMETERS  # noqa: E402
from tailsitter_fmu.trim import Status, trim  # noqa: E402

P = default_parameters()
G = P["g"]
MG = P["mass"] * G
C = P["chord"]
H = 1e-3
THETAS_DEG = np.concatenate([np.linspace(2.0, 88.0, 44), [89.0, 89.9, 90.0]])
FORCE_TOL = 1e-9 * MG
MOMENT_TOL = 1e-9 * MG * C
ACC_TOL = 1e-6 * G
QDOT_TOL = 1e-6 * G / C
PITCH_TOL = 1e-9


class Model:
    """A thin FMPy wrapper: one fresh instance per trim point."""

    def __init__(self, fmu_path: Path, unzip: Path):
        self.md = read_model_description(str(fmu_path))
        self.unzip = unzip
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}

    def probe(self, theta: float, V: float, omega: float, delta: float, h: float = H,
              params: dict[str, float] | None = None) -> dict[str, float]:
        fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(self.unzip),
                        modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="trim")
        fmu.instantiate()
        try:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            init = {"pitch0": theta, "u0": V * math.cos(theta), "w0": V * math.sin(theta), "v0": 0.0,
                    "p0": 0.0, "q0": 0.0, "r0": 0.0, "roll0": 0.0, "yaw0": 0.0,
                    "omega1": -omega, "omega2": omega, "delta1": delta, "delta2": delta}
            init.update({k: v for k, v in (params or {}).items() if k in VEHICLE_PARAMETERS})
            fmu.setReal([self.vr[k] for k in init], list(init.values()))
            fmu.exitInitializationMode()
            names = ["u", "w", "q", "pitch", "v", "p", "r", "F_x", "F_y", "F_z", "M_x", "M_y", "M_z", "airspeed", "alpha"]
            refs = [self.vr[n] for n in names]
            before = dict(zip(names, fmu.getReal(refs)))
            fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=h)
            after = dict(zip(names, fmu.getReal(refs)))
            fmu.terminate()
        finally:
            fmu.freeInstance()
        out = {f"{k}0": v for k, v in before.items()}
        out.update({f"d{k}": after[k] - before[k] for k in ("u", "w", "q", "pitch", "v", "p", "r")})
        return out


@pytest.fixture(scope="module")
def model(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Model:
    unzip = Path(extract(str(fmu_path), unzipdir=str(tmp_path_factory.mktemp("fmu_unzip"))))
    yield Model(fmu_path, unzip)
    shutil.rmtree(unzip, ignore_errors=True)


def equilibrium_errors(s: dict[str, float], theta: float, p: dict[str, float] = P) -> dict[str, float]:
    """Force/moment balance at t = 0 and drift over one step, each divided by its tolerance."""
    mg = p["mass"] * p["g"]
    scale = {"force": mg / MG, "moment": mg * p["chord"] / (MG * C), "acc": p["g"] / G, "qdot": p["g"] / p["chord"] * C / G}
    gb = mg * np.array([-math.sin(theta), 0.0, math.cos(theta)])
    F = np.array([s["F_x0"], s["F_y0"], s["F_z0"]]) + gb
    M = np.array([s["M_x0"], s["M_y0"], s["M_z0"]])
    return {
        "force": np.abs(F).max() / (FORCE_TOL * scale["force"]),
        "moment": np.abs(M).max() / (MOMENT_TOL * scale["moment"]),
        "du": abs(s["du"]) / H / (ACC_TOL * scale["acc"]),
        "dw": abs(s["dw"]) / H / (ACC_TOL * scale["acc"]),
        "dv": abs(s["dv"]) / H / (ACC_TOL * scale["acc"]),
        "dq": abs(s["dq"]) / H / (QDOT_TOL * scale["qdot"]),
        "dp": abs(s["dp"]) / H / (QDOT_TOL * scale["qdot"]),
        "dr": abs(s["dr"]) / H / (QDOT_TOL * scale["qdot"]),
        "dpitch": abs(s["dpitch"]) / PITCH_TOL,
    }


@pytest.fixture(scope="module")
def points():
    r = trim(np.radians(THETAS_DEG))
    assert np.all(r.status == Status.OK)
    assert np.all(r.within_limits)  # 2..90 deg is inside omega_max / delta_max: the FMU does not saturate
    return r


def test_every_trim_point_is_an_fmu_equilibrium(model, points):
    worst: dict[str, float] = {}
    failures = []
    for j in range(len(points)):
        th, V, w, d = (float(x[j]) for x in (points.point_theta, points.airspeed, points.omega, points.delta))
        s = model.probe(th, V, w, d)
        assert s["airspeed0"] == pytest.approx(V, abs=1e-9)
        if V > 0.1:
            assert s["alpha0"] == pytest.approx(th, abs=1e-9)
        assert s["pitch0"] == pytest.approx(th, abs=1e-9)
        e = equilibrium_errors(s, th)
        for k, v in e.items():
            worst[k] = max(worst.get(k, 0.0), v)
        if max(e.values()) > 1.0:
            failures.append((math.degrees(th), int(points.branch[j]), {k: f"{v:.3g}" for k, v in e.items() if v > 1}))
    assert len(points) >= 45 and set(points.branch.tolist()) <= {0, 1}
    assert not failures, f"{len(failures)} of {len(points)} trim points are not FMU equilibria: {failures[:5]}"
    print("worst error / tolerance:", {k: f"{v:.2g}" for k, v in worst.items()})


@pytest.mark.parametrize("theta_deg", [5.0, 36.0, 70.0, 90.0])
def test_negative_control_one_percent_omega_fails(model, theta_deg):
    r = trim(math.radians(theta_deg))
    th, V, w, d = (float(x[0]) for x in (r.point_theta, r.airspeed, r.omega, r.delta))
    good = equilibrium_errors(model.probe(th, V, w, d), th)
    bad = equilibrium_errors(model.probe(th, V, 1.01 * w, d), th)
    assert max(good.values()) <= 1.0
    assert bad["force"] > 1e3 and max(bad["du"], bad["dw"]) > 1e3, bad
    # and a 1 % elevon error (0.01 rad at hover, where delta = 0) is seen as a moment; 0.99 keeps
    # the 36 deg point (delta = -0.4955) inside delta_max = 0.5
    bad_d = equilibrium_errors(model.probe(th, V, w, 0.99 * d if abs(d) > 1e-3 else 0.01), th)
    assert bad_d["moment"] > 1e2 and bad_d["dq"] > 1e1, bad_d


def other_vehicles() -> list[dict[str, float]]:
    """Non-default vehicles (left/right symmetric) that exercise every term of the trim's M:
    dry area, AC ahead of / behind the CG, arms a_i and propeller positions p_i off the b2 axis."""
    sets = [
        {"dry_area": 0.03, "a1_x": 0.01, "a2_x": 0.01, "a1_z": -0.005, "a2_z": -0.005, "p1_z": 0.004,
         "p2_z": 0.004, "p1_x": 0.05, "p2_x": 0.05},
        {"mass": 0.6, "kf": 7.84e-6, "Cd0": 0.05, "Cla": 4.0, "ac_offset": -0.035, "xi_f": 0.5, "xi_m": 0.9,
         "chord": 0.25, "wing_area": 0.1, "omega_max": 2000.0, "delta_max": 1.5},
        {"ac_offset": 0.01, "xi_f": -0.3, "xi_m": 0.4, "delta_max": 1.5, "omega_max": 3000.0, "p1_z": -0.01,
         "p2_z": -0.01},
        # a vehicle with two cruise points per theta over a range (both branches of Corollary VII.2)
        {"mass": 1.15005, "rho": 1.01147, "kf": 4.44393e-06, "chord": 0.240786, "span": 0.901922,
         "wing_area": 0.150979, "dry_area": 0.0258955, "prop_radius": 0.093201, "Cd0": 0.0477385,
         "Cy0": 0.117558, "Cla": 2.89774, "ac_offset": -0.0327031, "xi_f": -0.873869, "xi_m": -0.0684217,
         "p1_x": -0.0177157, "p1_z": 0.012816, "p2_x": -0.0177157, "p2_z": 0.012816, "a1_x": -0.0284129,
         "a1_z": 0.0277748, "a2_x": -0.0284129, "a2_z": 0.0277748, "omega_max": 5000.0, "delta_max": 1.5},
    ]
    out = []
    for o in sets:
        p = with_overrides(None, o)
        check(p)
        out.append(p)
    return out


@pytest.mark.parametrize("k", range(4))
def test_other_vehicles_trim_points_are_fmu_equilibria(model, k):
    p = other_vehicles()[k]
    r = trim(np.radians(np.linspace(-175.0, 175.0, 71)), p)
    sel = np.flatnonzero(r.within_limits)
    assert sel.size >= 10
    failures = []
    for j in sel:
        th, V, w, d = (float(x[j]) for x in (r.point_theta, r.airspeed, r.omega, r.delta))
        e = equilibrium_errors(model.probe(th, V, w, d, params=p), th, p)
        if max(e.values()) > 1.0:
            failures.append((math.degrees(th), int(r.branch[j]), {n: f"{v:.3g}" for n, v in e.items() if v > 1}))
    assert not failures, f"{len(failures)} of {sel.size} points are not FMU equilibria: {failures[:5]}"
    if k == 3:
        two = np.isin(r.index[sel], np.flatnonzero(r.n_points == 2))
        assert two.sum() >= 10 and set(r.branch[sel][two].tolist()) == {0, 1}
