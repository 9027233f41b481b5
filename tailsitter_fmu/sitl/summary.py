"""The figures of a SITL flight, from the rows the bridge recorded (session.RECORD_COLUMNS) and the
autopilot's status texts: take-off, transition and landing times, the largest horizontal drift in the
VTOL take-off and landing, the cruise airspeed, the touchdown, the real-time factor, and whether the
vehicle ended standing upright on its tail.  The same figures for either autopilot: where ArduPilot
says when a transition is done ("Transition FW done") or the final descent starts ("Land final
started"), its words are taken; without them (PX4 says neither) the phases and the height are."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..flight.phases import CODES
from .session import RECORD_COLUMNS, tilt_deg

UPRIGHT_TILT_DEG = 15.0   # landed upright: on the ground at the end, the nose within this of vertical


@dataclass(frozen=True)
class Summary:
    takeoff_time: float            # s: the vehicle leaves the ground
    transition_start: float        # s: the first forward transition starts (nan: none)
    transition_time: float         # s: ... until ArduPilot says "Transition FW done"
    back_transition_time: float    # s: back-transition start until "Transition VTOL done" (nan: none)
    landing_time: float            # s: the last touchdown
    flight_time: float             # s: take-off to touchdown
    max_hover_drift: float         # m: horizontal distance from home in the VTOL take-off and the final descent
    cruise_airspeed: float         # m/s: mean airspeed in fixed-wing flight (nan: none)
    min_cruise_airspeed: float     # m/s
    touchdown_speed: float         # m/s: vertical speed at the last touchdown
    touchdown_tilt_deg: float      # deg: the nose from vertical at the last touchdown
    final_tilt_deg: float          # deg: the nose from vertical at the end
    landing_distance: float        # m: horizontal distance of the touchdown point from home (the take-off point)
    rest_distance: float           # m: ... of the point where the vehicle is at the end
    max_altitude: float            # m above home
    sim_time: float                # s simulated
    real_time_factor: float        # simulated / wall time, from ArduPilot's first packet
    landed_upright: bool

    def lines(self) -> list[str]:
        f = lambda x, fmt: "-" if not math.isfinite(x) else format(x, fmt)  # noqa: E731
        return [
            f"take-off at t = {f(self.takeoff_time, '.1f')} s; transition started at t = {f(self.transition_start, '.1f')} s,"
            f" took {f(self.transition_time, '.1f')} s; back-transition {f(self.back_transition_time, '.1f')} s",
            f"touchdown at t = {f(self.landing_time, '.1f')} s after {f(self.flight_time, '.1f')} s of flight, "
            f"{f(self.landing_distance, '.2f')} m from home (at the end {f(self.rest_distance, '.2f')} m)",
            f"largest horizontal drift in the VTOL take-off and landing: {f(self.max_hover_drift, '.2f')} m",
            f"cruise airspeed {f(self.cruise_airspeed, '.1f')} m/s (lowest {f(self.min_cruise_airspeed, '.1f')} m/s); "
            f"highest {f(self.max_altitude, '.1f')} m above home",
            f"touchdown: {f(self.touchdown_speed, '.2f')} m/s down, {f(self.touchdown_tilt_deg, '.1f')} deg from the "
            f"vertical; at the end {f(self.final_tilt_deg, '.1f')} deg: "
            + ("landed upright" if self.landed_upright else "NOT upright on its tail"),
            f"{f(self.sim_time, '.1f')} s simulated, {f(self.real_time_factor, '.1f')} x real time",
        ]


def _text_time(texts: list[tuple[float, str]], needle: str, after: float) -> float:
    for t, s in texts:
        if t >= after and needle in s:
            return t
    return math.nan


CRUISE_SETTLE = 5.0       # s: the cruise figures leave out the first seconds after the transition
CIRCUIT_TILT = 45.0       # deg: the nose pitched up more than this is no longer the circuit (circuit())
CLEAR_HEIGHT = 0.3        # m: a touchdown is the first contact after the contact points were this high
HOVER_TILT = 45.0         # deg: the nose further than this from the vertical has left VTOL flight (the transition)
DESCENT_HEIGHT = 6.0      # m above the take-off point: the final descent starts at its last downward crossing
                          # (without the autopilot's word for it; ArduPilot's Q_LAND_FINAL_ALT default)


def _phase_end(t: np.ndarray, phase: np.ndarray, code: int, start: float) -> float:
    """The first instant after ``start`` when the phase is no longer ``code``."""
    k = np.flatnonzero((t > start) & (phase != code))
    return float(t[k[0]]) if k.size else math.nan


def _descent_start(t: np.ndarray, height: np.ndarray, landing: float) -> float:
    """The last instant before ``landing`` when the height crossed DESCENT_HEIGHT going down."""
    before = t <= (landing if math.isfinite(landing) else t[-1])
    k = np.flatnonzero(before[1:] & (height[:-1] >= DESCENT_HEIGHT) & (height[1:] < DESCENT_HEIGHT))
    return float(t[k[-1] + 1]) if k.size else math.nan


def circuit(rows: np.ndarray, ix: dict[str, int]) -> np.ndarray:
    """The fixed-wing flight of the mission proper: from CRUISE_SETTLE s after the transition until the
    last mission item (the landing, whose approach slows down) begins, the nose less than CIRCUIT_TILT deg
    from level.  (The phase and the mission item are the autopilot's word, which reaches the bridge late
    when it comes over UDP on a loaded machine -- PX4's, seconds of simulated time at 20 x real time -- or not
    at all; the nose pitched up is the back-transition already, whatever the label says.)"""
    t, phase, seq = rows[:, 0], rows[:, ix["phase"]], rows[:, ix["ap_mission_seq"]]
    fw = phase == CODES["cruise"]
    if not fw.any():
        return fw
    fw &= t >= t[np.flatnonzero(fw)[0]] + CRUISE_SETTLE
    return fw & (seq < seq.max()) & (tilt_deg(rows, ix) > 90.0 - CIRCUIT_TILT)


def summarise(rows: np.ndarray, texts: list[tuple[float, str]], wall: float) -> Summary:
    """``wall``: wall-clock seconds from ArduPilot's first packet to the end of the flight."""
    ix = {n: i for i, n in enumerate(RECORD_COLUMNS)}
    t = rows[:, 0]
    nan = math.nan
    ground = rows[:, ix["ground_force"]] > 0
    phase = rows[:, ix["phase"]]
    clear = rows[:, ix["ground_clearance"]] > CLEAR_HEIGHT
    flying = np.flatnonzero(clear)
    if flying.size:
        takeoff_k = int(np.flatnonzero(~ground[: flying[0]])[0]) if (~ground[: flying[0]]).any() else int(flying[0])
        # the first instants after the start (settling on the contact points) are not a take-off
        on_before = np.flatnonzero(ground[: flying[0]])
        takeoff_k = int(on_before[-1] + 1) if on_before.size else takeoff_k
        after = np.flatnonzero(ground[flying[-1]:])
        land_k = int(flying[-1] + after[0]) if after.size else -1
    else:
        takeoff_k, land_k = -1, -1
    takeoff = float(t[takeoff_k]) if takeoff_k >= 0 else nan
    landing = float(t[land_k]) if land_k >= 0 else nan
    tr = np.flatnonzero(phase == CODES["transition"])
    tr_start = float(t[tr[0]]) if tr.size else nan
    tr_done = _text_time(texts, "Transition FW done", tr_start) if tr.size else nan
    if tr.size and not math.isfinite(tr_done):
        tr_done = _phase_end(t, phase, CODES["transition"], tr_start)
    bt = np.flatnonzero(phase == CODES["back-transition"])
    bt_start = float(t[bt[0]]) if bt.size else nan
    bt_done = _text_time(texts, "Transition VTOL done", bt_start) if bt.size else nan
    if bt.size and not math.isfinite(bt_done):
        bt_done = _phase_end(t, phase, CODES["back-transition"], bt_start)
    k0 = takeoff_k if takeoff_k >= 0 else 0   # home: where it took off from
    horiz = np.hypot(rows[:, ix["pos_n"]] - rows[k0, ix["pos_n"]], rows[:, ix["pos_e"]] - rows[k0, ix["pos_e"]])
    descend = _text_time(texts, "Land final started", 0.0)   # the vertical descent below Q_LAND_FINAL_ALT
    if not math.isfinite(descend):
        descend = _descent_start(t, rows[k0, ix["pos_d"]] - rows[:, ix["pos_d"]], landing)
    # the VTOL take-off: labelled take-off, and until the nose first pitches over (a label that reaches the bridge
    # late, as PX4's can on a loaded machine, would put the transition and the circuit's first metres in it)
    tilt = tilt_deg(rows, ix)
    vtol = (phase == CODES["takeoff"]) & (t >= takeoff if takeoff == takeoff else False)
    over = np.flatnonzero(vtol & (tilt > HOVER_TILT))
    if over.size:
        vtol &= t < t[over[0]]
    if math.isfinite(descend):
        vtol |= (t >= descend) & (t <= (landing if math.isfinite(landing) else t[-1]))
    cruise = circuit(rows, ix)
    V = rows[:, ix["airspeed"]]
    vz = rows[:, ix["vel_d"]]
    return Summary(
        takeoff_time=takeoff, transition_start=tr_start, transition_time=tr_done - tr_start,
        back_transition_time=bt_done - bt_start, landing_time=landing, flight_time=landing - takeoff,
        max_hover_drift=float(horiz[vtol].max()) if vtol.any() else nan,
        cruise_airspeed=float(V[cruise].mean()) if cruise.any() else nan,
        min_cruise_airspeed=float(V[cruise].min()) if cruise.any() else nan,
        touchdown_speed=float(vz[max(0, land_k - 1)]) if land_k >= 0 else nan,
        touchdown_tilt_deg=float(tilt[land_k]) if land_k >= 0 else nan,
        final_tilt_deg=float(tilt[-1]), landing_distance=float(horiz[land_k]) if land_k >= 0 else nan,
        rest_distance=float(horiz[-1]),
        max_altitude=float(rows[0, ix["pos_d"]] - rows[:, ix["pos_d"]].min()),
        sim_time=float(t[-1]), real_time_factor=float(t[-1]) / wall if wall > 0 else nan,
        landed_upright=bool(land_k >= 0 and ground[-1] and tilt[-1] < UPRIGHT_TILT_DEG))
