"""A PX4 ULog (.ulg) as the columns of a result CSV (docs/logs.md), read with pyulog.

Topics (instance 0 of each): ``vehicle_attitude`` (``q``: FRD body -> NED, Hamilton),
``vehicle_local_position`` (``x y z``, ``vx vy vz``: NED from the EKF2 origin),
``vehicle_angular_velocity`` (``xyz``, rad/s; else ``sensor_combined.gyro_rad``) whose samples are
the time base, ``sensor_combined.accelerometer_m_s2`` (specific force; else ``vehicle_acceleration``),
``actuator_motors`` (relative thrust, turned into the motors' signals by the log's THR_MDL_FAC) and
``actuator_servos`` (normalised; else ``actuator_outputs``, PWM) through the actuator map (px4_mixer.py), ``vehicle_status`` (``arming_state``, ``nav_state`` -> column ``mode``,
``vehicle_type``, ``in_transition_mode``, ``in_transition_to_fw``, ``is_vtol_tailsitter``),
optionally ``airspeed_validated.true_airspeed_m_s`` and ``vehicle_land_detected.landed``.

A PX4 tail sitter (``is_vtol_tailsitter``) estimates its attitude in the multicopter frame (x towards
the belly in hover, z towards the tail); the FMU's fixed-wing axes are x_fw = -z_mc, y_fw = y_mc,
z_fw = x_mc (what PX4's fixed-wing attitude controller does to the rotation matrix for a tail
sitter), i.e. q_fw = q_mc (x) q_y(+90 deg); rates and accelerations are rotated alike.

``time`` is the ULog ``timestamp`` in seconds: the autopilot's clock since its boot.
"""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import numpy as np

from ..flight.phases import CODES
from .common import FloatArray, LogError, LogInfo, Series, assemble, median_rate, quat_mul
from .px4_mixer import MOTORS, SERVOS, ActuatorMap, motor_signal

# q_y(+90 deg): the fixed-wing axes of a tail sitter in its multicopter frame
Q_MC_FW = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])
ARMED = 2                                 # vehicle_status.ARMING_STATE_ARMED
ROTARY_WING, FIXED_WING = 1, 2            # vehicle_status.vehicle_type
NAV_TAKEOFF = (17, 22)                    # AUTO_TAKEOFF, AUTO_VTOL_TAKEOFF
NAV_LAND = (12, 18, 20)                   # DESCEND, AUTO_LAND, AUTO_PRECLAND
NAV_TURN = (4, 21)                        # AUTO_LOITER, ORBIT (a turn in fixed-wing flight)
TOPICS = ("vehicle_attitude", "vehicle_local_position", "vehicle_angular_velocity", "sensor_combined",
          "vehicle_acceleration", "actuator_motors", "actuator_servos", "actuator_outputs", "vehicle_status",
          "airspeed_validated", "vehicle_land_detected")


class _Log:
    def __init__(self, path: Path) -> None:
        from pyulog import ULog
        from pyulog.exceptions import ULogException

        self.path = str(path)
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                self.u = ULog(self.path, list(TOPICS))
        except ULogException as e:
            raise LogError(f"{self.path}: not a readable ULog ({e})") from None
        except Exception as e:  # pyulog raises what its parser meets in a damaged file
            raise LogError(f"{self.path}: a corrupt ULog ({type(e).__name__}: {e})") from None
        if self.u.file_corruption:
            raise LogError(f"{self.path}: a corrupt ULog: pyulog skipped damaged messages")
        self.topics = {}
        for d in self.u.data_list:
            if d.multi_id == 0:
                self.topics[d.name] = d.data

    def get(self, topic: str) -> dict[str, np.ndarray] | None:
        d = self.topics.get(topic)
        return d if d is not None and d["timestamp"].size else None

    def need(self, topic: str, why: str, fields: tuple[str, ...]) -> dict[str, np.ndarray]:
        d = self.get(topic)
        if d is None:
            raise LogError(f"{self.path}: no {topic} messages ({why})")
        missing = [f for f in fields if f not in d]
        if missing:
            raise LogError(f"{self.path}: {topic} has no field {missing[0]} ({why})")
        return d


def _t(d: dict[str, np.ndarray]) -> FloatArray:
    return np.asarray(d["timestamp"], dtype=np.float64) * 1e-6


def _vec(d: dict[str, np.ndarray], name: str, n: int) -> FloatArray:
    return np.stack([np.asarray(d[f"{name}[{i}]"], dtype=float) for i in range(n)], axis=-1)


def _fields(d: dict[str, np.ndarray], name: str, n: int) -> tuple[str, ...]:
    return tuple(f"{name}[{i}]" for i in range(n))


def _tailsitter(log: _Log, status: dict[str, np.ndarray]) -> bool:
    if "is_vtol_tailsitter" not in status:
        raise LogError(f"{log.path}: vehicle_status has no is_vtol_tailsitter (PX4 before 1.9?): cannot tell "
                       "whether the attitude is a tail sitter's multicopter frame")
    return bool(np.any(status["is_vtol_tailsitter"]))


def _to_fw(v: FloatArray) -> FloatArray:
    """A body vector (n, 3) of the multicopter frame in the tail sitter's fixed-wing axes."""
    return np.stack([-v[:, 2], v[:, 1], v[:, 0]], axis=-1)


def phases(armed: np.ndarray, landed: np.ndarray, nav: np.ndarray, vtype: np.ndarray, trans: np.ndarray,
           to_fw: np.ndarray, path: str = "") -> np.ndarray:
    """The phase code per sample of PX4's state (docs/logs.md): ground while disarmed or landed; a VTOL
    transition (in_transition_mode) is transition or back-transition; take-off and landing navigation
    states; a loiter or orbit in fixed-wing flight is a turn; else hover (rotary wing) or cruise
    (fixed wing)."""
    bad = sorted(set(np.unique(vtype[armed == ARMED]).astype(int).tolist()) - {ROTARY_WING, FIXED_WING})
    if bad:
        raise LogError(f"{path}: vehicle_status.vehicle_type = {bad[0]} while armed: not a rotary or fixed "
                       "wing flight")
    fw = vtype == FIXED_WING
    out = np.where(fw, CODES["cruise"], CODES["hover"])
    out[np.isin(nav, NAV_TURN) & fw] = CODES["turn"]
    out[np.isin(nav, NAV_TAKEOFF)] = CODES["takeoff"]
    out[np.isin(nav, NAV_LAND)] = CODES["landing"]
    out[(trans != 0) & (to_fw != 0)] = CODES["transition"]
    out[(trans != 0) & (to_fw == 0)] = CODES["back-transition"]
    out[(armed != ARMED) | (landed != 0)] = CODES["ground"]
    return out


def _actuators(log: _Log, amap: ActuatorMap, thrust_factor: float) -> Series:
    mot, srv = log.get("actuator_motors"), log.get("actuator_servos")
    if mot is not None and srv is not None:
        m = motor_signal(_vec(mot, "control", MOTORS), thrust_factor)   # relative thrust -> the motor's signal
        s = _vec(srv, "control", SERVOS)
        tm, ts = _t(mot), _t(srv)
        # one time line: the servos' values at the motors' times (linear; both at the allocator's rate)
        s_at = np.stack([np.interp(tm, ts, s[:, i]) for i in range(SERVOS)], axis=-1)
        keep = (tm >= ts[0]) & (tm <= ts[-1])
        if keep.sum() < 2:
            raise LogError(f"{log.path}: actuator_motors and actuator_servos do not overlap in time")
        u = amap.from_normalised(m[keep], s_at[keep], tm[keep])
        return Series("actuator_motors/actuator_servos", tm[keep], {n: u[:, i] for i, n in enumerate(
            ("omega1", "omega2", "delta1", "delta2"))})
    out = log.get("actuator_outputs")
    if out is None:
        raise LogError(f"{log.path}: no actuator_motors/actuator_servos and no actuator_outputs: the actuator "
                       "commands are not in the log")
    if amap.pwm_mixer is None:
        raise LogError(f"{log.path}: only actuator_outputs (PWM), and the actuator map has no [pwm] mixer")
    from ..sitl.mixer import MixerError, load_mixer

    try:
        mixer = load_mixer(None if amap.pwm_mixer == "builtin" else amap.pwm_mixer)
        pwm = _vec(out, "output", 16)
        u = mixer.inputs(pwm)
    except MixerError as e:
        raise LogError(f"{log.path}: actuator_outputs: {e}") from None
    return Series("actuator_outputs", _t(out), {n: u[:, i] for i, n in enumerate(("omega1", "omega2", "delta1",
                                                                                   "delta2"))})


def read_ulg(path: str | Path, amap: ActuatorMap) -> tuple[dict[str, FloatArray], LogInfo]:
    log = _Log(Path(path))
    params = {k: float(v) for k, v in log.u.initial_parameters.items()}
    lowpass: dict[str, float] = {}      # PX4's second-order low-pass filters of the topics read
    p = log.path
    status = log.need("vehicle_status", "arming, flight mode and VTOL state",
                      ("arming_state", "nav_state", "vehicle_type", "in_transition_mode", "in_transition_to_fw"))
    ts_frame = _tailsitter(log, status)
    att = log.need("vehicle_attitude", "the attitude", _fields({}, "q", 4))
    q = _vec(att, "q", 4)
    if ts_frame:
        q = quat_mul(q, Q_MC_FW)
    attitude = Series("vehicle_attitude", _t(att), {f"quat_{c}": q[:, i] for i, c in enumerate("wxyz")})
    pos = log.need("vehicle_local_position", "the position and velocity", ("x", "y", "z", "vx", "vy", "vz"))
    nav = Series("vehicle_local_position", _t(pos), {"pos_n": pos["x"], "pos_e": pos["y"], "pos_d": pos["z"],
                                                     "vel_n": pos["vx"], "vel_e": pos["vy"], "vel_d": pos["vz"]})
    av = log.get("vehicle_angular_velocity")
    sc = log.get("sensor_combined")
    if av is not None:
        t_rate, w = _t(av), _vec(log.need("vehicle_angular_velocity", "the body rates", _fields({}, "xyz", 3)), "xyz", 3)
        lowpass |= _cutoff(params, "IMU_GYRO_CUTOFF", ("p", "q", "r"))
    elif sc is not None:
        t_rate, w = _t(sc), _vec(log.need("sensor_combined", "the body rates", _fields({}, "gyro_rad", 3)), "gyro_rad", 3)
    else:
        raise LogError(f"{p}: no vehicle_angular_velocity and no sensor_combined: the body rates are not in the log")
    if sc is not None and "accelerometer_m_s2[0]" in sc:
        t_acc, a = _t(sc), _vec(sc, "accelerometer_m_s2", 3)
    else:
        va = log.need("vehicle_acceleration", "the specific force (or sensor_combined)", _fields({}, "xyz", 3))
        t_acc, a = _t(va), _vec(va, "xyz", 3)
        lowpass |= _cutoff(params, "IMU_ACCEL_CUTOFF", ("accel_x", "accel_y", "accel_z"))
    if ts_frame:
        w, a = _to_fw(w), _to_fw(a)
    rates = Series("body rates", t_rate, {"p": w[:, 0], "q": w[:, 1], "r": w[:, 2]})
    accel = Series("specific force", t_acc, {"accel_x": a[:, 0], "accel_y": a[:, 1], "accel_z": a[:, 2]})
    act = _actuators(log, amap, params.get("THR_MDL_FAC", 0.0))
    continuous = {"rates": rates, "accel": accel, "nav": nav, "act": act}
    air = log.get("airspeed_validated")
    if air is not None and "true_airspeed_m_s" in air:
        v = np.asarray(air["true_airspeed_m_s"], dtype=float)
        ok = np.isfinite(v)
        if ok.sum() >= 2:
            continuous["air"] = Series("airspeed_validated", _t(air)[ok], {"airspeed": v[ok]})
    discrete = {"status": Series("vehicle_status", _t(status), {
        "mode": status["nav_state"], "_arming": status["arming_state"], "_vtype": status["vehicle_type"],
        "_trans": status["in_transition_mode"], "_to_fw": status["in_transition_to_fw"]})}
    land = log.get("vehicle_land_detected")
    if land is not None and "landed" in land:
        discrete["land"] = Series("vehicle_land_detected", _t(land), {"_landed": land["landed"]})
    cols = assemble(p, t_rate, attitude, continuous, discrete)
    arming = cols.pop("_arming")
    cols["armed"] = (arming == ARMED).astype(float)
    landed = cols.pop("_landed", np.zeros_like(arming))
    cols["phase"] = phases(arming, landed, cols["mode"], cols.pop("_vtype"), cols.pop("_trans"), cols.pop("_to_fw"),
                           p).astype(float)
    return cols, LogInfo("ulg", params, lowpass, median_rate(act.t))


def _cutoff(params: dict[str, float], name: str, cols: tuple[str, ...]) -> dict[str, float]:
    """The columns filtered by PX4's low-pass ``name`` (vehicle_angular_velocity: IMU_GYRO_CUTOFF,
    vehicle_acceleration: IMU_ACCEL_CUTOFF; sensor_combined is not low-passed), when the log has it > 0."""
    return {c: params[name] for c in cols} if params.get(name, 0.0) > 0.0 else {}
