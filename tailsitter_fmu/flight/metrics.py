"""A flown scenario: its result (``ScenarioResult``), its figures (``compute_metrics``) and its printed
summary.  The runner (runner.py, closed_loop.py) makes the result; this module is below it."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..parameters import Params
from .phases import CODES
from .plan import Plan
from .settings import Scenario


@dataclass
class ScenarioResult:
    scenario: Scenario
    result: np.ndarray  # structured (RESULT_DTYPE): time, outputs, inputs, phase, ref_* setpoints
    plan: Plan
    metrics: dict[str, float]
    params: Params

    def summary(self) -> str:
        return summarize(self)


def longest_run(mask: np.ndarray, dt: float) -> float:
    """Longest continuous stretch (s) where ``mask`` holds."""
    best = cur = 0
    for m in mask:
        cur = cur + 1 if m else 0
        best = max(best, cur)
    return best * dt


def saturation_time(r: np.ndarray, params: Mapping[str, float], dt: float, active: np.ndarray) -> float:
    wmax, dmax = params["omega_max"], params["delta_max"]
    tol = 1e-9
    at = ((np.abs(r["omega1"]) >= wmax - tol) | (np.abs(r["omega2"]) >= wmax - tol)
          | (np.abs(r["omega1"]) <= tol) | (np.abs(r["omega2"]) <= tol)
          | (np.abs(r["delta1"]) >= dmax - tol) | (np.abs(r["delta2"]) >= dmax - tol))
    return longest_run(at & active, dt)


def terminal_speed(params: Mapping[str, float]) -> float:
    """Lemma III.1: the nose-down terminal speed sqrt(2 m g / (rho S Cd0)) (ker Phi_mv = b1)."""
    return math.sqrt(2 * params["mass"] * params["g"] / (params["rho"] * params["wing_area"] * params["Cd0"]))


def compute_metrics(sc: Scenario, r: np.ndarray, pl: Plan, params: Mapping[str, float]) -> dict[str, float]:
    t = r["time"]
    dt = sc.step
    pos = np.stack([r["pos_n"], r["pos_e"], r["pos_d"]], axis=1)
    err = np.linalg.norm(pos - pl.pos, axis=1)
    ctl = ~pl.cut  # the reference means nothing once the propellers are cut
    m: dict[str, float] = {"duration": float(t[-1]), "max_position_error": float(err[ctl].max()),
                           "final_position_error": float(err[ctl][-1])}
    m["longest_saturation"] = saturation_time(r, params, dt, ~pl.cut)
    V = r["airspeed"]
    if sc.turbulence.on:  # speeds relative to the mean wind: the turbulence is not a speed error
        vg = np.stack([r["vel_n"], r["vel_e"], r["vel_d"]], axis=1)
        V = np.linalg.norm(vg - pl.wind_mean, axis=1)
    if sc.kind == "hover":
        m["peak_position_error"] = float(err.max())
        m["max_altitude_error"] = float(np.abs(pos[:, 2] - pl.pos[:, 2]).max())
        m["min_pitch_deg"] = float(np.degrees(r["pitch"].min()))
    elif sc.kind == "transition":
        s, ph = sc.spec, pl.phases
        Vc = s.cruise_speed
        cru = (t >= ph["cruise_start"]) & (t < ph["decel_start"])
        ok = np.abs(V - Vc) < 0.5
        # transition time: from the start of the acceleration until the speed stays within 0.5 m/s
        bad = np.flatnonzero(cru & ~ok)
        t_reach = float(t[bad[-1]] + dt) if bad.size else float(t[np.flatnonzero(cru)[0]])
        acc_seg = (t >= ph["accel_start"]) & (t < ph["cruise_start"])
        bad_a = np.flatnonzero(acc_seg & ~ok)
        if not bad.size:
            t_reach = float(t[bad_a[-1]] + dt) if bad_a.size else ph["accel_start"]
        m["transition_time"] = t_reach - ph["accel_start"]
        m["cruise_speed_error"] = float(np.abs(V[cru] - Vc).max())
        m["cruise_altitude_error"] = float(np.abs(pos[cru, 2] - pl.pos[cru, 2]).max())
        m["cruise_pitch_deg"] = float(np.degrees(np.mean(r["pitch"][cru])))
        hov = t >= ph["hover_start"]
        hovering = (V < 0.3) & (np.degrees(r["pitch"]) > 85.0)
        bad_h = np.flatnonzero(~hovering & (t >= ph["decel_start"]))
        m["back_transition_time"] = float((t[bad_h[-1]] + dt) - ph["decel_start"]) if bad_h.size else 0.0
        m["back_climb"] = float(-(pl.pos[-1, 2] - pl.pos[0, 2]))
        m["final_speed"] = float(np.linalg.norm([r["vel_n"][-1], r["vel_e"][-1], r["vel_d"][-1]]))
        m["final_pitch_deg"] = float(np.degrees(r["pitch"][-1]))
        m["hover_max_position_error"] = float(err[hov].max())
    elif sc.kind == "turn":
        s, ph = sc.spec, pl.phases
        yaw = np.unwrap(r["yaw"])
        m["heading_change_deg"] = float(np.degrees(yaw[-1] - yaw[0]))
        m["heading_change_requested_deg"] = float(s.heading_change_deg)
        m["altitude_gained"] = float(-(pos[-1, 2] - pos[0, 2]))
        m["altitude_requested"] = float(-(pl.pos[-1, 2] - pl.pos[0, 2]))
        turning = (t >= ph["turn_start"]) & (t <= ph["turn_end"])
        m["max_sideslip_deg"] = float(np.degrees(np.abs(r["beta"][turning]).max()))
        m["max_bank_deg"] = float(np.degrees(np.abs(r["roll"][turning]).max()))
        m["max_speed_error"] = float(np.abs(V - s.speed).max())
    elif sc.kind == "mission":
        m.update(mission_metrics(sc, r, pl, err))
    elif sc.kind == "deadstick":
        vt = terminal_speed(params)
        m["terminal_speed_expected"] = vt
        m["terminal_speed"] = float(V[-1])
        m["terminal_speed_error_pct"] = float(100.0 * (V[-1] - vt) / vt)
        m["final_pitch_deg"] = float(np.degrees(r["pitch"][-1]))
        m["final_vel_d"] = float(r["vel_d"][-1])
        m["altitude_lost"] = float(pos[-1, 2] - pos[0, 2])
    return m


def tilt_deg(r: np.ndarray) -> np.ndarray:
    """Angle of the nose axis b1 from the vertical (deg): 0 standing on the tail, 90 lying flat."""
    up = -2.0 * (r["quat_x"] * r["quat_z"] - r["quat_w"] * r["quat_y"])   # -(R_b->NED)[2, 0]
    n = r["quat_w"] ** 2 + r["quat_x"] ** 2 + r["quat_y"] ** 2 + r["quat_z"] ** 2
    return np.degrees(np.arccos(np.clip(up / n, -1.0, 1.0)))


def mission_metrics(sc: Scenario, r: np.ndarray, pl: Plan, err: np.ndarray) -> dict[str, float]:
    """Touchdown (the first sample of the landing phase with a contact point on the ground): its
    vertical and horizontal speeds, the attitude (tilt of b1 from the vertical, pitch), the distance from
    the planned touchdown point; lift-off; the largest tracking error in the air (take-off to touchdown)
    and in the cruise; the deepest penetration after touchdown and the tilt at the end (still standing?).
    NaN where there was no touchdown in the landing phase."""
    t, T = r["time"], pl.phases
    nan = float("nan")
    landing = (t >= T["landing"] - 1e-9) & (r["ground_force"] > 0.0)
    k = int(np.argmax(landing)) if landing.any() else None
    tilt = tilt_deg(r)
    m: dict[str, float] = {}
    m["liftoff_time"] = float(t[np.argmax((t >= T["takeoff"] - 1e-9) & (r["ground_force"] <= 0.0))])
    m["touchdown_time"] = float(t[k]) if k is not None else nan
    m["touchdown_vertical_speed"] = float(r["vel_d"][k]) if k is not None else nan
    m["touchdown_horizontal_speed"] = float(np.hypot(r["vel_n"][k], r["vel_e"][k])) if k is not None else nan
    m["touchdown_tilt_deg"] = float(tilt[k]) if k is not None else nan
    m["touchdown_pitch_deg"] = float(np.degrees(r["pitch"][k])) if k is not None else nan
    m["touchdown_position_error"] = (float(np.hypot(r["pos_n"][k] - pl.pos[k, 0], r["pos_e"][k] - pl.pos[k, 1]))
                                     if k is not None else nan)
    m["max_penetration"] = float(max(0.0, -r["ground_clearance"][k:].min())) if k is not None else nan
    air = (t >= T["takeoff"] - 1e-9) & ((t < t[k]) if k is not None else ~pl.cut)
    m["max_tracking_error"] = float(err[air].max()) if air.any() else nan
    cru = pl.phase == CODES["cruise"]
    m["cruise_max_position_error"] = float(err[cru].max()) if cru.any() else nan
    m["final_tilt_deg"] = float(tilt[-1])
    return m


def summarize(res: ScenarioResult) -> str:
    sc, m = res.scenario, res.metrics
    head = f"scenario {sc.common.name or sc.kind} ({sc.kind}, {m['duration']:.1f} s at step {sc.step:g} s)"
    lines = [head]
    air = []
    if sc.wind.speed > 0:
        frm = sc.wind.from_deg if sc.wind.from_deg is not None else sc.common.heading_deg
        air.append(f"steady wind {sc.wind.speed:g} m/s from {frm:g} deg")
    if sc.turbulence.on:
        t = sc.turbulence
        turb = res.plan.wind - res.plan.wind_mean
        name = t.intensity or f"W20 = {t.wind_20ft:.2f} m/s"
        air.append(f"{name} turbulence (seed {int(t.seed)}, scale {t.scale:g}): rms {np.sqrt(np.mean(turb**2, axis=0)).round(2).tolist()} "
                   "m/s (n, e, d)")
    if air:
        vane = "on" if sc.controller.weathervane else "off"
        lines.append("; ".join(air) + f"; weathervane {vane}")
    if sc.kind == "hover":
        lines.append(f"gust {sc.gust.speed:g} m/s: peak position error {m['peak_position_error']:.3f} m, "
                     f"final {m['final_position_error']:.4f} m, max altitude error {m['max_altitude_error']:.3f} m, "
                     f"lowest pitch {m['min_pitch_deg']:.1f} deg")
    elif sc.kind == "transition":
        lines.append(f"transition to {sc.spec.cruise_speed:g} m/s in {m['transition_time']:.2f} s; cruise: speed error "
                     f"<= {m['cruise_speed_error']:.3f} m/s, altitude error <= {m['cruise_altitude_error']:.3f} m, "
                     f"pitch {m['cruise_pitch_deg']:.1f} deg")
        lines.append(f"back-transition (climbing {m['back_climb']:.1f} m) to hover in {m['back_transition_time']:.2f} s; "
                     f"final position error {m['final_position_error']:.3f} m, speed {m['final_speed']:.3f} m/s, "
                     f"pitch {m['final_pitch_deg']:.1f} deg")
    elif sc.kind == "turn":
        lines.append(f"heading change {m['heading_change_deg']:.1f} deg (asked {m['heading_change_requested_deg']:g}), "
                     f"altitude gained {m['altitude_gained']:.2f} m (asked {m['altitude_requested']:.2f}), "
                     f"max sideslip {m['max_sideslip_deg']:.2f} deg, max roll {m['max_bank_deg']:.1f} deg, "
                     f"max speed error {m['max_speed_error']:.2f} m/s")
    elif sc.kind == "mission":
        lines.append(f"lift-off at {m['liftoff_time']:.2f} s; largest tracking error in the air {m['max_tracking_error']:.3f} "
                     f"m (cruise {m['cruise_max_position_error']:.3f} m)")
        lines.append(f"touchdown at {m['touchdown_time']:.2f} s: vertical speed {m['touchdown_vertical_speed']:.3f} m/s, "
                     f"horizontal {m['touchdown_horizontal_speed']:.3f} m/s, tilt {m['touchdown_tilt_deg']:.2f} deg from "
                     f"the vertical, {m['touchdown_position_error']:.3f} m from the planned point; deepest penetration "
                     f"{1000 * m['max_penetration']:.1f} mm; tilt at the end {m['final_tilt_deg']:.2f} deg")
    elif sc.kind == "deadstick":
        lines.append(f"terminal speed {m['terminal_speed']:.3f} m/s (Lemma III.1: {m['terminal_speed_expected']:.3f} m/s, "
                     f"{m['terminal_speed_error_pct']:+.3f} %), pitch {m['final_pitch_deg']:.2f} deg, "
                     f"altitude lost {m['altitude_lost']:.0f} m")
    lines.append(f"max position error vs reference {m['max_position_error']:.3f} m; longest actuator saturation "
                 f"{m['longest_saturation']:.2f} s" + (" (before the cut)" if sc.kind == "deadstick" else
                                                        " (in the air)" if sc.kind == "mission" else ""))
    return "\n".join(lines)
