"""The ``mission`` scenario's settings and timeline: ``MissionSpec``, the start of every segment
(``mission_times``) and the standing start.  Below both settings.py (a scenario's duration and initial
state) and mission.py (the reference profile, which the module docstring there describes)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class MissionSpec:
    """A whole flight from the ground and back (flight/mission.py): stand, take off vertically, climb,
    transition, a racetrack circuit in cruise (two 180 deg turns) that brings the vehicle back over its
    take-off point, back-transition (climbing), descend, land on the tail, stand.  Heights are of the
    centre of mass above the ground plane (the parameter ground_d)."""

    ground_before: float = 2.0  # s standing on the tail, motors off
    takeoff_rate: float = 0.8  # m/s, vertical
    takeoff_height: float = 3.0  # m: the take-off ends here, the climb starts
    climb_rate: float = 1.0  # m/s, vertical (a vertical climb through the air beyond ~1.5 m/s is unstable)
    cruise_height: float = 12.0  # m
    hover_before: float = 2.0  # s of hover at cruise height before the transition
    cruise_speed: float = 12.0  # m/s (ground speed along the circuit)
    accel_time: float = 8.0  # s, 1-cosine speed ramp of the transition
    leg_time: float = 3.0  # s straight before the first turn and after the second
    turn_rate_deg: float = 15.0  # deg/s, both turns to the right
    turn_ramp: float = 1.5  # s, 1-cosine ramp of the turn rate
    decel_time: float = 10.0  # s, the back-transition
    back_climb_rate: float = 3.0  # m/s, peak climb of the back-transition (0 to 5)
    back_climb_end: float = 1.0  # the climb (a sine arch) ends at this fraction of decel_time (0 to 1]
    hover_after: float = 3.0  # s of hover after the back-transition
    descent_rate: float = 1.0  # m/s
    approach_height: float = 3.0  # m: the descent ends here, the landing starts
    landing_rate: float = 0.4  # m/s, the vertical speed asked at touchdown
    landing_hold: float = 1.0  # s on the ground with the motors running, then they stop
    ground_after: float = 2.0  # s standing, motors off
    into_wind: bool = True  # transition and back-transition into the steady wind (else along heading_deg)
    vane_offset_deg: float = 90.0  # heading in the take-off, descent and landing: a wing tip into the wind


TAKEOFF_RAMP = 1.0  # s: 1-cosine onset of the take-off climb rate
RATE_RAMP = 2.0  # s: 1-cosine changes of the climb and descent rates


def turn_duration(s: MissionSpec) -> float:
    """One 180 deg turn: the ramps plus the time at the full rate."""
    return 180.0 / s.turn_rate_deg + s.turn_ramp


def long_leg(s: MissionSpec) -> float:
    """The leg between the turns (s at cruise speed) that brings the back-transition over the take-off."""
    return 2.0 * s.leg_time + 0.5 * s.accel_time + 0.5 * s.decel_time


def back_climb(s: MissionSpec) -> float:
    """Height gained in the back-transition: the integral of back_climb_rate sin(pi x / back_climb_end),
    x = (t - start) / decel_time, over the first back_climb_end of it."""
    return 2.0 * s.back_climb_rate * s.decel_time * s.back_climb_end / math.pi


def mission_times(s: MissionSpec, t0: float = 0.0) -> dict[str, float]:
    """The start of every segment (s), and ``end``.  Raises ValueError naming the key when the heights
    and rates leave no room for a segment."""
    T: dict[str, float] = {}
    t = t0 + s.ground_before
    T["takeoff"] = t
    hold = (s.takeoff_height - 0.5 * s.takeoff_rate * TAKEOFF_RAMP) / s.takeoff_rate
    if hold < 0:
        raise ValueError(f"takeoff_height = {s.takeoff_height:g} m is below the {0.5 * s.takeoff_rate * TAKEOFF_RAMP:g} "
                         "m the take-off climbs while its rate builds up")
    t += TAKEOFF_RAMP + hold
    T["climb"] = t
    gain = s.cruise_height - s.takeoff_height
    ramps = RATE_RAMP * (s.takeoff_rate + s.climb_rate) / 2.0 + RATE_RAMP * s.climb_rate / 2.0
    hold = (gain - ramps) / s.climb_rate
    if hold < 0:
        raise ValueError(f"cruise_height = {s.cruise_height:g} m leaves no room for the climb from takeoff_height = "
                         f"{s.takeoff_height:g} m at climb_rate = {s.climb_rate:g} m/s (at least "
                         f"{s.takeoff_height + ramps:.3g} m)")
    t += 2 * RATE_RAMP + hold
    T["hover_before"] = t
    t += s.hover_before
    T["transition"] = t
    t += s.accel_time
    T["cruise"] = t
    T["turn1"] = t + s.leg_time
    T["turn2"] = T["turn1"] + turn_duration(s) + long_leg(s)
    t = T["turn2"] + turn_duration(s) + s.leg_time
    T["back-transition"] = t
    t += s.decel_time
    T["hover_after"] = t
    t += s.hover_after
    T["descent"] = t
    drop = s.cruise_height + back_climb(s) - s.approach_height
    ramps = RATE_RAMP * s.descent_rate / 2.0 + RATE_RAMP * (s.descent_rate + s.landing_rate) / 2.0
    hold = (drop - ramps) / s.descent_rate
    if hold < 0:
        raise ValueError(f"approach_height = {s.approach_height:g} m leaves no room for the descent from "
                         f"{s.cruise_height + back_climb(s):.3g} m at descent_rate = {s.descent_rate:g} m/s")
    t += 2 * RATE_RAMP + hold
    T["landing"] = t
    t += s.approach_height / s.landing_rate
    T["touchdown"] = t
    t += s.landing_hold
    T["ground_after"] = t
    T["end"] = t + s.ground_after
    return T


def standing_offsets(params: Mapping[str, float]) -> tuple[float, float]:
    """(height of the centre of mass above the tail, static sinkage of the standing vehicle), m."""
    h_cg = 0.75 * params["chord"] - params["ac_offset"]
    sink = params["mass"] * params["g"] / (4.0 * params["ground_stiffness"])
    return h_cg, sink


def standing_state(heading_deg: float, params: Mapping[str, float]) -> dict[str, float]:
    """The initial-state parameters of the mission: standing on the tail at rest, in equilibrium, the
    belly towards ``heading_deg``."""
    h_cg, sink = standing_offsets(params)
    return {"pos_n0": 0.0, "pos_e0": 0.0, "pos_d0": params["ground_d"] - h_cg + sink, "u0": 0.0, "v0": 0.0,
            "w0": 0.0, "p0": 0.0, "q0": 0.0, "r0": 0.0, "roll0": 0.0, "pitch0": 0.5 * math.pi,
            "yaw0": math.radians(heading_deg)}
