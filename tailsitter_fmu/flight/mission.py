"""The ``mission`` scenario's reference: a whole flight from the ground and back.

Phases (flight/phases.py): ``ground`` (standing on the tail, motors off) / ``takeoff`` (vertical, to
``takeoff_height``) / ``climb`` (to ``cruise_height``, turning towards the runway heading, then
``hover_before``) / ``transition`` (1-cosine speed ramp to ``cruise_speed``) / ``cruise`` (a racetrack:
``leg_time`` straight, a 180 deg right turn, a long leg back, a second 180 deg right turn,
``leg_time`` straight) / ``back-transition`` (climbing deceleration as in the ``transition`` kind, then
``hover_after``) / ``descent`` (to ``approach_height``) / ``landing`` (at ``landing_rate`` down to the
ground, then ``landing_hold`` on it with the motors running) / ``ground`` (motors off).

The long leg back is ``2 leg_time + accel_time / 2 + decel_time / 2`` long (in time at cruise
speed), so that the back-transition ends over the take-off point: the transition covers
``cruise_speed accel_time / 2`` (the mean of its 1-cosine ramp), the back-transition
``cruise_speed decel_time / 2``, and a 180 deg turn with symmetric ramps comes back to the along-track
position it started from, ``2 R`` to the side; two right turns cancel the side steps.

Heights are of the tail (the contact points of the upright vehicle) above the ground plane
``ground_d``, so the timeline does not depend on the vehicle: the centre of mass is
``0.75 chord - ac_offset`` above the tail (fmu_src/model.c, the contact points) and the vehicle starts
at the static sinkage of its four contact points, ``m g / (4 ground_stiffness)``, at rest: the standing
equilibrium.  The runway heading (transition, circuit, back-transition) is the direction the steady
wind comes from (``into_wind``), else ``heading_deg``; the vehicle starts facing ``heading_deg`` and the
plan turns it to the runway during the climb.  Near the ground (take-off and landing) the heading law
puts the wing tip into the wind (``vane_offset_deg``, docs/control.md): the MAVion then hovers upright
in a side wind and touches down on its tail.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .mission_timeline import (RATE_RAMP, TAKEOFF_RAMP, MissionSpec, back_climb, long_leg, mission_times,
                               standing_offsets, standing_state, turn_duration)
from .phases import CODES
from .settings import Scenario

__all__ = ["MissionSpec", "MissionProfile", "back_climb", "long_leg", "mission_profile", "mission_times",
           "runway_heading", "standing_offsets", "standing_state", "turn_duration"]


def _ramp(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 - np.cos(np.pi * np.clip(x, 0.0, 1.0)))


@dataclass
class MissionProfile:
    speed: np.ndarray  # (n,) along the heading, m/s
    yaw: np.ndarray  # (n,) rad
    yaw_rate: np.ndarray  # (n,) rad/s
    pos_d: np.ndarray  # (n,) NED down of the centre of mass
    vel_d: np.ndarray  # (n,)
    cut: np.ndarray  # (n,) bool: motors off (on the ground)
    phase: np.ndarray  # (n,) phase codes
    vane_offset: np.ndarray  # (n,) rad, the heading law's offset from the air direction
    times: dict[str, float]
    runway: float  # rad


def runway_heading(sc: Scenario) -> float:
    """The heading of the transition and the circuit: into the steady wind (``into_wind``), else
    heading_deg."""
    psi0 = math.radians(sc.common.heading_deg)
    w = sc.wind
    if sc.spec.into_wind and w.speed > 0 and w.from_deg is not None:
        return math.radians(w.from_deg)
    return psi0


def mission_profile(sc: Scenario, t: np.ndarray, params: Mapping[str, float]) -> MissionProfile:
    s = sc.spec
    T = mission_times(s)
    n = t.size
    dt = sc.step
    # vertical: climb rate (up) in pieces, 1-cosine between the rates
    up = np.zeros(n)
    a = T["takeoff"]
    up += np.where((t >= a) & (t < T["climb"]), s.takeoff_rate * _ramp((t - a) / TAKEOFF_RAMP), 0.0)
    a, b = T["climb"], T["hover_before"]
    seg = (t >= a) & (t < b)
    rise = s.takeoff_rate + (s.climb_rate - s.takeoff_rate) * _ramp((t - a) / RATE_RAMP)
    fall = s.climb_rate * (1.0 - _ramp((t - (b - RATE_RAMP)) / RATE_RAMP))
    up += np.where(seg, np.minimum(rise, fall), 0.0)
    a, b = T["back-transition"], T["hover_after"]
    x = np.clip((t - a) / (s.decel_time * s.back_climb_end), 0.0, 1.0)
    up += np.where((t >= a) & (t < b), s.back_climb_rate * np.sin(np.pi * x), 0.0)
    a, b = T["descent"], T["landing"]
    seg = (t >= a) & (t < b)
    down1 = s.descent_rate * _ramp((t - a) / RATE_RAMP)
    down2 = s.descent_rate + (s.landing_rate - s.descent_rate) * _ramp((t - (b - RATE_RAMP)) / RATE_RAMP)
    up -= np.where(seg, np.where(t < b - RATE_RAMP, down1, down2), 0.0)
    up -= np.where((t >= T["landing"]) & (t < T["touchdown"]), s.landing_rate, 0.0)
    h_cg, sink = standing_offsets(params)
    stand = params["ground_d"] - h_cg + sink  # pos_d of the standing vehicle
    pos_d = stand - np.concatenate([[0.0], np.cumsum(0.5 * (up[1:] + up[:-1]) * dt)])
    pos_d[t >= T["touchdown"] - 1e-9] = stand
    pos_d = np.minimum(pos_d, stand)
    # horizontal speed along the heading
    speed = np.zeros(n)
    a = T["transition"]
    speed += np.where((t >= a) & (t < T["cruise"]), s.cruise_speed * _ramp((t - a) / s.accel_time), 0.0)
    speed += np.where((t >= T["cruise"]) & (t < T["back-transition"]), s.cruise_speed, 0.0)
    a = T["back-transition"]
    speed += np.where((t >= a) & (t < T["hover_after"]), s.cruise_speed * (1.0 - _ramp((t - a) / s.decel_time)), 0.0)
    # heading: from heading_deg to the runway during the climb, then the two turns
    psi0 = math.radians(sc.common.heading_deg)
    psi_r = runway_heading(sc)
    turn = (psi_r - psi0 + math.pi) % (2 * math.pi) - math.pi
    a, b = T["climb"], T["transition"]
    x = np.clip((t - a) / (b - a), 0.0, 1.0)
    rate = np.where((t >= a) & (t < b), turn * 0.5 * math.pi / (b - a) * np.sin(np.pi * x), 0.0)
    r = math.radians(s.turn_rate_deg)
    for key in ("turn1", "turn2"):
        t1 = T[key]
        t2 = t1 + turn_duration(s)
        prof = np.where(t < t1 + s.turn_ramp, _ramp((t - t1) / s.turn_ramp), 1.0 - _ramp((t - t2 + s.turn_ramp) / s.turn_ramp))
        rate += r * np.where((t < t1) | (t > t2), 0.0, prof)
    yaw = psi0 + turn * _ramp(x)  # exact during the climb
    after = t >= b
    yaw_c = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])
    yaw = np.where(after, psi_r + yaw_c - yaw_c[np.argmax(after)] if after.any() else 0.0, yaw)
    # phases, motors, heading-law offset
    code = np.full(n, float(CODES["ground"]))
    for key, name in (("takeoff", "takeoff"), ("climb", "climb"), ("transition", "transition"), ("cruise", "cruise"),
                      ("back-transition", "back-transition"), ("descent", "descent"), ("landing", "landing"),
                      ("ground_after", "ground")):
        code[t >= T[key] - 1e-9] = CODES[name]
    cut = (t < T["takeoff"] - 1e-9) | (t >= T["ground_after"] - 1e-9)
    near = ((t >= T["takeoff"] - 1e-9) & (t < T["climb"] - 1e-9)) | (t >= T["descent"] - 1e-9)
    vane = np.where(near, math.radians(s.vane_offset_deg), 0.0)
    vel_d = -up
    vel_d[t >= T["touchdown"] - 1e-9] = 0.0
    return MissionProfile(speed=speed, yaw=yaw, yaw_rate=rate, pos_d=pos_d, vel_d=vel_d, cut=cut, phase=code,
                          vane_offset=vane, times=T, runway=psi_r)
