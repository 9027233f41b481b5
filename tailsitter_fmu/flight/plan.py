"""The reference a scenario asks the vehicle to fly, at every communication point: position,
velocity, acceleration, heading and its rate, the flight phase, and the wind inputs (the gust, the
steady wind and the Dryden turbulence of flight/turbulence.py, generated along the planned flight).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..linearize import OperatingPoint
from .control import Reference, TrimTable
from .mission import mission_profile
from .phases import CODES
from .settings import Gust, Scenario, Wind, turn_time
from .turbulence import flight_turbulence


def _ramp(x: np.ndarray) -> np.ndarray:
    """0 -> 1 smoothly (1-cosine) for x from 0 to 1."""
    return 0.5 * (1.0 - np.cos(np.pi * np.clip(x, 0.0, 1.0)))


@dataclass
class Plan:
    """The reference at every communication point, plus the phase times used by the summary."""

    t: np.ndarray
    pos: np.ndarray  # (n, 3) NED
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray
    wind: np.ndarray  # (n, 3) NED wind inputs (air w.r.t. ground): mean wind + turbulence
    cut: np.ndarray  # bool: propellers cut (deadstick)
    phases: dict[str, float]
    start: OperatingPoint
    wind_mean: np.ndarray | None = None  # (n, 3) the gust and the steady wind alone
    phase: np.ndarray | None = None  # (n,) phase code (flight/phases.py) at every point
    vane_offset: np.ndarray | None = None  # (n,) rad: the heading law's offset from the air direction

    def __post_init__(self) -> None:
        if self.wind_mean is None:
            self.wind_mean = self.wind
        if self.phase is None:
            self.phase = np.zeros(self.t.size)
        if self.vane_offset is None:
            self.vane_offset = np.zeros(self.t.size)

    def reference(self, k: int) -> Reference:
        return Reference(self.pos[k], self.vel[k], self.acc[k], float(self.yaw[k]), float(self.yaw_rate[k]),
                         float(self.vane_offset[k]))


def gust_profile(g: Gust, t: np.ndarray, heading: float) -> np.ndarray:
    if g.speed <= 0:
        return np.zeros((t.size, 3))
    t1 = g.start + g.rise
    t2 = t1 + g.hold
    s = np.where(t < t1, _ramp((t - g.start) / g.rise), 1.0 - _ramp((t - t2) / g.fall))
    frm = math.radians(g.from_deg) if g.from_deg is not None else heading
    # wind blowing from azimuth `frm`: it moves towards frm + 180 deg
    w = -g.speed * np.stack([np.cos(frm) * s, np.sin(frm) * s, 0.0 * s], axis=1)
    return w


def wind_profile(w: Wind, t: np.ndarray, heading: float) -> np.ndarray:
    """The steady wind: 1-cosine onset over ``rise`` s from t = 0, then constant."""
    if w.speed <= 0:
        return np.zeros((t.size, 3))
    s = _ramp(t / w.rise) if w.rise > 0 else np.ones(t.size)
    frm = math.radians(w.from_deg) if w.from_deg is not None else heading
    return -w.speed * np.stack([np.cos(frm) * s, np.sin(frm) * s, 0.0 * s], axis=1)


def _phases(sc: Scenario, t: np.ndarray, ph: dict[str, float]) -> np.ndarray:
    """Phase code at every time: a phase starts at its boundary time (inclusive)."""
    code = np.full(t.size, float(CODES["hover"] if sc.kind == "hover" or sc.kind == "transition" else CODES["cruise"]))
    eps = 1e-9
    if sc.kind == "transition":
        for key, name in (("accel_start", "transition"), ("cruise_start", "cruise"), ("decel_start", "back-transition"),
                          ("hover_start", "hover")):
            code[t >= ph[key] - eps] = CODES[name]
    elif sc.kind == "turn":
        code[(t >= ph["turn_start"] - eps) & (t < ph["turn_end"] - eps)] = CODES["turn"]
    elif sc.kind == "deadstick":
        code[t >= ph["cut"] - 1e-12] = CODES["deadstick"]
    return code


def plan(sc: Scenario, table: TrimTable, params: Mapping[str, float] | None = None) -> Plan:
    """The reference of ``sc`` at every communication point; ``params`` (the vehicle: a mission stands on
    the ground, so its heights depend on the geometry and the ground) default to the scenario's."""
    dt = sc.step
    n = int(math.floor(sc.duration / dt + 1e-9))
    t = np.arange(n + 1) * dt
    psi0 = math.radians(sc.common.heading_deg)
    s = sc.spec
    if sc.kind == "mission":
        return _mission_plan(sc, table, t, sc.params() if params is None else params)
    speed = np.zeros(t.size)  # along the heading
    climb = np.zeros(t.size)  # up
    yaw_rate = np.zeros(t.size)
    cut = np.zeros(t.size, dtype=bool)
    phases: dict[str, float] = {}
    V0 = 0.0
    if sc.kind == "transition":
        t_a = s.hover_before
        t_c = t_a + s.accel_time
        t_d = t_c + s.cruise_time
        t_h = t_d + s.decel_time
        phases = {"accel_start": t_a, "cruise_start": t_c, "decel_start": t_d, "hover_start": t_h}
        up = _ramp((t - t_a) / s.accel_time)
        down = 1.0 - _ramp((t - t_d) / s.decel_time)
        speed = s.cruise_speed * np.where(t < t_d, up, down)
        x = np.clip((t - t_d) / s.decel_time, 0.0, 1.0)
        climb = s.back_climb_rate * np.sin(np.pi * x)
    elif sc.kind == "turn":
        V0 = s.speed
        speed[:] = s.speed
        t0 = s.straight_before
        tt = turn_time(s)
        t1 = t0 + tt
        sign = 1.0 if s.heading_change_deg > 0 else -1.0
        rate = math.radians(s.turn_rate_deg) * sign
        prof = np.where(t < t0 + s.ramp, _ramp((t - t0) / s.ramp), 1.0 - _ramp((t - t1 + s.ramp) / s.ramp))
        prof = np.where((t < t0) | (t > t1), 0.0, prof)
        yaw_rate = rate * prof
        climb = s.climb_rate * prof
        phases = {"turn_start": t0, "turn_end": t1}
    elif sc.kind == "deadstick":
        V0 = s.speed
        speed[:] = s.speed
        cut = t >= s.cut_time - 1e-12
        phases = {"cut": s.cut_time}
    yaw = psi0 + np.concatenate([[0.0], np.cumsum(0.5 * (yaw_rate[1:] + yaw_rate[:-1]) * dt)])
    vel = np.stack([speed * np.cos(yaw), speed * np.sin(yaw), -climb], axis=1)
    pos = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, axis=0)])
    pos[:, 2] -= sc.common.altitude
    acc = np.gradient(vel, dt, axis=0) if t.size > 1 else np.zeros_like(vel)
    mean, wind = _air(sc, t, -pos[:, 2], vel, yaw, psi0)
    return Plan(t=t, pos=pos, vel=vel, acc=acc, yaw=yaw, yaw_rate=yaw_rate, wind=wind, cut=cut,
                phases=phases, start=table.at(V0), wind_mean=mean, phase=_phases(sc, t, phases))


def _air(sc: Scenario, t: np.ndarray, height: np.ndarray, vel: np.ndarray, yaw: np.ndarray,
         psi0: float) -> tuple[np.ndarray, np.ndarray]:
    """(mean wind: gust + steady wind, wind inputs: with the turbulence) along the plan."""
    mean = gust_profile(sc.gust, t, psi0) + wind_profile(sc.wind, t, psi0)
    wind = mean
    if sc.turbulence.on:
        turb = flight_turbulence(t, height, vel - mean, yaw, sc.turbulence.dryden(), int(sc.turbulence.seed))
        rise = sc.turbulence.rise
        wind = mean + (turb * _ramp(t / rise)[:, None] if rise > 0 else turb)
    return mean, wind


def _mission_plan(sc: Scenario, table: TrimTable, t: np.ndarray, params: Mapping[str, float]) -> Plan:
    m = mission_profile(sc, t, params)
    dt = sc.step
    vel = np.stack([m.speed * np.cos(m.yaw), m.speed * np.sin(m.yaw), m.vel_d], axis=1)
    pos = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, axis=0)])
    pos[:, 2] = m.pos_d
    acc = np.gradient(vel, dt, axis=0)
    mean, wind = _air(sc, t, params["ground_d"] - pos[:, 2], vel, m.yaw, math.radians(sc.common.heading_deg))
    return Plan(t=t, pos=pos, vel=vel, acc=acc, yaw=m.yaw, yaw_rate=m.yaw_rate, wind=wind, cut=m.cut,
                phases=m.times, start=table.at(0.0), wind_mean=mean, phase=m.phase, vane_offset=m.vane_offset)
