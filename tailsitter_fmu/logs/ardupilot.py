"""An ArduPlane DataFlash log (.bin) as the columns of a result CSV (docs/logs.md).

Sources (ArduPlane 4.5 message names):

- attitude ``XKQ`` (EKF3 quaternion, body->NED, the plane's body axes: x nose, y right wing, z belly,
  also for a tail sitter, whose AHRS keeps the fixed-wing axes); position and velocity ``XKF1``
  (``PN PE PD`` m from the EKF origin, ``VN VE VD``); both from the EKF3 core that ``XKF4.PI`` names
  primary at each instant;
- body rates and specific force ``IMU`` instance 0 (``GyrX..Z`` rad/s, ``AccX..Z`` m/s2, body axes);
- airspeed ``ARSP`` instance 0 (optional: a log without it has no ``airspeed`` column);
- servo outputs ``RCOU`` ``C1..C14`` (PWM, us) through the SITL bridge's mixer
  (tailsitter_fmu/sitl/mixer.py) to ``omega1 omega2 delta1 delta2``; RCOU comes at 25 Hz, and between
  its samples the outputs are reconstructed at the loop rate from the rate controllers' outputs the log
  holds at the loop rate (``RATE``, ``TSIT``, ``PIDR``, ``PIDP``: logs/servo_rate.py), linear elsewhere;
- ``MODE`` (the flight mode number, column ``mode``), ``STAT`` (``Armed``, ``isFlying``, ``Stage``)
  and, for a tail sitter (``Q_TAILSIT_ENABLE`` > 0), ``QTUN`` (``Trn``: the transition state,
  ``Ast``: assisted flight) and ``CMD`` (the mission item flown) for the ``phase`` column (:func:`phases`).

``time`` is ArduPilot's ``TimeUS`` in seconds: the autopilot's clock since its boot.  ``log_gap`` (present
when there are any) is 1 inside a gap of the IMU, XKQ, XKF1 or RCOU samples: messages the log dropped
when it could not keep up (DSF.Dp), which no interpolation recovers.  ``omega1_alt .. delta2_alt``: the
actuators another way the log allows between the RCOU samples (servo_rate.Reconstruction.alternative).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..flight.phases import CODES
from .common import FloatArray, LogError, LogInfo, Series, assemble, hold, median_rate
from .dataflash import DataFlash
from .servo_rate import ControllerSet, check, reconstruct

# ArduPlane's flight modes (mode number -> phase code; None: the phase follows the autopilot's flight
# stage, STAT.Stage).  Modes not listed are refused by name.
MODE_NAMES = {0: "MANUAL", 1: "CIRCLE", 2: "STABILIZE", 3: "TRAINING", 4: "ACRO", 5: "FBWA", 6: "FBWB", 7: "CRUISE",
              8: "AUTOTUNE", 10: "AUTO", 11: "RTL", 12: "LOITER", 13: "TAKEOFF", 14: "AVOID_ADSB", 15: "GUIDED",
              16: "INITIALISING", 17: "QSTABILIZE", 18: "QHOVER", 19: "QLOITER", 20: "QLAND", 21: "QRTL",
              22: "QAUTOTUNE", 23: "QACRO", 24: "THERMAL", 25: "LOITER_ALT_QLAND", 26: "AUTOLAND"}
_C = CODES
MODE_PHASE: dict[int, int | None] = {
    0: _C["cruise"], 2: _C["cruise"], 3: _C["cruise"], 4: _C["cruise"], 5: _C["cruise"], 6: _C["cruise"],
    7: _C["cruise"], 8: _C["cruise"], 24: _C["cruise"], 1: _C["turn"], 12: _C["turn"], 13: _C["takeoff"],
    16: _C["ground"], 17: _C["hover"], 18: _C["hover"], 19: _C["hover"], 22: _C["hover"], 23: _C["hover"],
    20: _C["landing"], 21: _C["landing"], 25: _C["landing"], 26: _C["landing"],
    10: None, 11: None, 14: None, 15: None}
# ArduPlane's FlightStage (STAT.Stage) -> phase code
STAGE_PHASE = {1: _C["takeoff"], 2: _C["hover"], 3: _C["cruise"], 4: _C["landing"], 7: _C["climb"]}
# Tailsitter_Transition states (QTUN.Trn): ANGLE_WAIT_FW (VTOL flight; with Ast the forward transition),
# ANGLE_WAIT_VTOL (the back-transition), DONE (fixed-wing flight)
TRN_VTOL, TRN_BACK, TRN_FW = 0, 1, 2
# MAV_CMD of the mission item being flown (CMD.CId): a take-off or a landing in VTOL flight
ITEM_TAKEOFF = (22, 84)   # NAV_TAKEOFF, NAV_VTOL_TAKEOFF
ITEM_LAND = (21, 85)      # NAV_LAND, NAV_VTOL_LAND
AUTO = 10
IMU_INSTANCE = 0
ARSP_INSTANCE = 0
# the second-order low-pass filters ArduPilot applies to the IMU samples it logs (AP_InertialSensor)
LOWPASS = {"INS_GYRO_FILTER": ("p", "q", "r"), "INS_ACCEL_FILTER": ("accel_x", "accel_y", "accel_z")}
MAX_SERVOS = 14


def _need(log: DataFlash, name: str, why: str) -> dict[str, np.ndarray]:
    t = log.table(name)
    if t is None or t["TimeUS"].size == 0:
        raise LogError(f"{log.path}: no {name} messages ({why}); is it a log of ArduPlane with the default "
                       "LOG_BITMASK?")
    return t


def _seconds(t: np.ndarray) -> FloatArray:
    return np.asarray(t, dtype=np.float64) * 1e-6


def _texts(log: DataFlash) -> list[str]:
    out = []
    for name, col in (("VER", "FWS"), ("MSG", "Message")):
        t = log.table(name)
        if t is not None:
            out += [s.split(b"\0")[0].decode("ascii", "replace") for s in t[col]]
    return out


def _params(log: DataFlash) -> dict[str, float]:
    t = log.table("PARM")
    if t is None:
        return {}
    return {n.split(b"\0")[0].decode("ascii", "replace"): float(v) for n, v in zip(t["Name"], t["Value"])}


def _check_vehicle(log: DataFlash) -> None:
    firmware = [s for s in _texts(log) if s.startswith(("ArduPlane", "ArduCopter", "ArduRover", "ArduSub",
                                                        "Blimp", "AntennaTracker", "ArduHeli"))]
    if not firmware:
        raise LogError(f"{log.path}: no firmware string (VER or MSG 'ArduPlane V...'): cannot tell which "
                       "vehicle wrote it, and the flight modes are numbered per vehicle")
    if not firmware[0].startswith("ArduPlane"):
        raise LogError(f"{log.path}: written by {firmware[0]!r}; tail sitters fly ArduPlane, whose flight "
                       "modes this reader maps (another vehicle numbers them differently)")


def _primary(log: DataFlash, t: FloatArray) -> np.ndarray:
    """The EKF3 core that XKF4.PI names primary at the times t (core 0 without XKF4.PI)."""
    k4 = log.table("XKF4")
    if k4 is None or "PI" not in k4:
        return np.zeros(t.size, dtype=int)
    ts, i = np.unique(_seconds(k4["TimeUS"]), return_index=True)
    return hold(t, ts, k4["PI"][i].astype(int)).astype(int)


def _lane_series(log: DataFlash, table: dict[str, np.ndarray], name: str, cols: dict[str, str]) -> Series:
    """A per-core EKF3 table as one series: at each time stamp, the core that is primary then,
    interpolated to that time from its own samples."""
    c = table["C"].astype(int)
    t_all = np.unique(_seconds(table["TimeUS"]))
    prim = _primary(log, t_all)
    for k in np.unique(prim):
        if not np.any(c == k):
            raise LogError(f"{log.path}: XKF4 names EKF3 core {k} primary, {name} has no sample of it")
    vals: dict[str, FloatArray] = {}
    for out_name, col in cols.items():
        v = np.empty(t_all.size)
        for k in np.unique(prim):
            sel = c == k
            tk, idx = np.unique(_seconds(table["TimeUS"][sel]), return_index=True)
            m = prim == k
            v[m] = np.interp(t_all[m], tk, np.asarray(table[col][sel], dtype=float)[idx])
        vals[out_name] = v
    return Series(f"{name} (EKF3 primary core)", t_all, vals)


def _mission_item(log: DataFlash) -> Series | None:
    """The MAV_CMD of the mission item being flown, from CMD: ArduPilot writes the whole mission when the
    log starts (CNum 0 .. CTot-1 at one time stamp) and then each item as it starts.  Before the first
    started item the current one is the item before it (AUTO flies a mission in order); 0: none."""
    cmd = log.table("CMD")
    if cmd is None or cmd["TimeUS"].size == 0:
        return None
    t, num, cid = _seconds(cmd["TimeUS"]), cmd["CNum"].astype(int), cmd["CId"].astype(int)
    n = int(cmd["CTot"][0])
    dump = n if (num.size >= n and np.array_equal(num[:n], np.arange(n)) and np.all(t[:n] == t[0])) else 0
    ts, items = list(t[dump:]), list(cid[dump:])
    if dump:
        first = int(num[dump]) - 1 if num.size > dump else 1
        ts.insert(0, float(t[0]))
        items.insert(0, int(cid[first]) if 1 <= first < n else 0)
    return Series("CMD", np.asarray(ts), {"_item": np.asarray(items, dtype=float)})


def phases(mode: np.ndarray, armed: np.ndarray, flying: np.ndarray, stage: np.ndarray, trn: np.ndarray | None,
           ast: np.ndarray | None, path: str = "", item: np.ndarray | None = None) -> np.ndarray:
    """The phase code (flight/phases.py) per sample of ArduPlane's state (docs/logs.md):

    1. ground while disarmed or not flying (STAT.Armed, STAT.isFlying);
    2. else the flight mode's phase (MODE_PHASE); AUTO, RTL, GUIDED and AVOID_ADSB follow the flight
       stage (STAGE_PHASE: takeoff, VTOL -> hover, normal -> cruise, land -> landing, abort -> climb);
    3. a tail sitter's transition state (QTUN.Trn, held between samples) refines hover, cruise and turn:
       ANGLE_WAIT_VTOL -> back-transition, ANGLE_WAIT_FW with assisted flight -> transition,
       ANGLE_WAIT_FW alone -> hover, DONE -> cruise (turn stays turn);
    4. hover in AUTO while the mission item (CMD) is a (VTOL) take-off -> takeoff, a (VTOL) landing -> landing.
    """
    n = mode.size
    out = np.empty(n, dtype=int)
    unknown = sorted(set(np.unique(mode).astype(int).tolist()) - set(MODE_PHASE))
    if unknown:
        raise LogError(f"{path}: flight mode {unknown[0]} is not an ArduPlane 4.5 mode this reader maps "
                       f"(known: {', '.join(f'{k} {v}' for k, v in sorted(MODE_NAMES.items()))})")
    by_mode = np.array([MODE_PHASE.get(int(m)) if MODE_PHASE.get(int(m)) is not None else -1 for m in mode])
    staged = by_mode < 0
    bad = sorted(set(np.unique(stage[staged]).astype(int).tolist()) - set(STAGE_PHASE))
    if bad:
        raise LogError(f"{path}: STAT.Stage = {bad[0]} is not an ArduPlane flight stage (1 takeoff, 2 VTOL, "
                       "3 normal, 4 land, 7 abort landing)")
    out[:] = by_mode
    if staged.any():
        out[staged] = np.array([STAGE_PHASE[int(s)] for s in stage[staged]])
    if trn is not None and ast is not None:
        refine = np.isin(out, (_C["hover"], _C["cruise"], _C["turn"]))
        t, a = trn.astype(int), ast.astype(int) != 0
        out[refine & (t == TRN_BACK)] = _C["back-transition"]
        out[refine & (t == TRN_VTOL) & a] = _C["transition"]
        out[refine & (t == TRN_VTOL) & ~a] = _C["hover"]
        out[refine & (t == TRN_FW) & (out != _C["turn"])] = _C["cruise"]
    if item is not None:
        vtol_auto = (out == _C["hover"]) & (mode == AUTO)
        out[vtol_auto & np.isin(item, ITEM_TAKEOFF)] = _C["takeoff"]
        out[vtol_auto & np.isin(item, ITEM_LAND)] = _C["landing"]
    out[(armed == 0) | (flying == 0)] = _C["ground"]
    return out


def lowpass(params: dict[str, float]) -> dict[str, float]:
    """column -> cutoff (Hz) of the IMU's low-pass filters (INS_GYRO_FILTER, INS_ACCEL_FILTER; 0: off)."""
    return {c: params[name] for name, cols in LOWPASS.items() if params.get(name, 0.0) > 0.0 for c in cols}


def read_bin(path: str | Path, mixer) -> tuple[dict[str, FloatArray], LogInfo]:  # mixer: sitl.mixer.Mixer
    from ..sitl.mixer import MixerError

    with DataFlash(path) as log:
        p = log.path
        _check_vehicle(log)
        imu = _need(log, "IMU", "the body rates and accelerations")
        sel = imu["I"] == IMU_INSTANCE
        if not sel.any():
            raise LogError(f"{p}: no IMU message of instance {IMU_INSTANCE}")
        t_imu, idx = np.unique(_seconds(imu["TimeUS"][sel]), return_index=True)
        rates = Series(f"IMU {IMU_INSTANCE}", t_imu, {
            "p": imu["GyrX"][sel][idx], "q": imu["GyrY"][sel][idx], "r": imu["GyrZ"][sel][idx],
            "accel_x": imu["AccX"][sel][idx], "accel_y": imu["AccY"][sel][idx], "accel_z": imu["AccZ"][sel][idx]})

        xkq = _need(log, "XKQ", "the EKF3 attitude quaternion")
        xkf1 = _need(log, "XKF1", "the EKF3 position and velocity")
        att = _lane_series(log, xkq, "XKQ", {"quat_w": "Q1", "quat_x": "Q2", "quat_y": "Q3", "quat_z": "Q4"})
        nav = _lane_series(log, xkf1, "XKF1", {"pos_n": "PN", "pos_e": "PE", "pos_d": "PD", "vel_n": "VN",
                                              "vel_e": "VE", "vel_d": "VD"})

        rcou = _need(log, "RCOU", "the servo outputs")
        k = sum(1 for i in range(1, MAX_SERVOS + 1) if f"C{i}" in rcou)
        t_rc, first = np.unique(_seconds(rcou["TimeUS"]), return_index=True)
        pwm = np.stack([np.asarray(rcou[f"C{i}"], dtype=float)[first] for i in range(1, k + 1)], axis=-1)
        try:
            mixer.inputs(pwm)               # the logged samples themselves, refused by name
        except MixerError as e:
            raise LogError(f"{p}: RCOU at t = {_mixer_time(e, t_rc)}: {e}") from None
        params = _params(log)
        loop = 1.0 / median_rate(t_imu)
        sets = _controller_sets(log)
        rec = reconstruct(t_rc, pwm, sets, t_imu, loop)
        lo, hi = _servo_range(params, pwm)
        u = mixer.inputs(np.clip(rec.pwm, lo, hi))
        alt = mixer.inputs(np.clip(rec.alternative, lo, hi))
        check_us = check(t_rc, pwm, sets, loop) if rec.share > 0.0 else (float("nan"), float("nan"))
        names = ("omega1", "omega2", "delta1", "delta2")
        act = Series("RCOU", rec.t, {n: u[:, i] for i, n in enumerate(names)}
                     | {f"{n}_alt": alt[:, i] for i, n in enumerate(names)})

        continuous = {"rates": rates, "nav": nav, "act": act}
        arsp = log.table("ARSP")
        if arsp is not None and np.any(arsp["I"] == ARSP_INSTANCE):
            s = arsp["I"] == ARSP_INSTANCE
            continuous["air"] = Series(f"ARSP {ARSP_INSTANCE}", _seconds(arsp["TimeUS"][s]),
                                       {"airspeed": arsp["Airspeed"][s]})

        mode = _need(log, "MODE", "the flight mode")
        stat = _need(log, "STAT", "armed, flying and the flight stage")
        discrete = {"mode": Series("MODE", _seconds(mode["TimeUS"]), {"mode": mode["Mode"]}),
                    "stat": Series("STAT", _seconds(stat["TimeUS"]), {"armed": stat["Armed"], "_flying": stat["isFlying"],
                                                                      "_stage": stat["Stage"]})}
        qtun = log.table("QTUN")
        tailsitter = params.get("Q_TAILSIT_ENABLE", 0.0) > 0.0
        if tailsitter and qtun is not None and "Trn" in qtun and "Ast" in qtun:
            discrete["qtun"] = Series("QTUN", _seconds(qtun["TimeUS"]), {"_trn": qtun["Trn"], "_ast": qtun["Ast"]})
        item = _mission_item(log)
        if item is not None:
            discrete["item"] = item
        cols = assemble(p, t_imu, att, continuous, discrete)
        gap = _gaps(cols["time"], [Series(f"IMU {IMU_INSTANCE}", t_imu), att, nav, Series("RCOU", t_rc)])
        if gap.any():
            cols["log_gap"] = gap.astype(float)
        cols["phase"] = phases(cols["mode"], cols["armed"], cols.pop("_flying"), cols.pop("_stage"),
                               cols.pop("_trn", None), cols.pop("_ast", None), p, cols.pop("_item", None)).astype(float)
        return cols, LogInfo("bin", params, lowpass(params), median_rate(t_rc), rec.share,
                             tuple(sorted(rec.used)), check_us, 1.0 / loop)


GAP_STEPS = 3.0      # a source's step this many times its median one: messages the log dropped


def _gaps(t: FloatArray, sources: list[Series]) -> np.ndarray:
    """(n,) bool: the times t inside a gap of any of ``sources`` (a step longer than GAP_STEPS times its
    median: the log dropped its messages there; an identification leaves those samples out)."""
    out = np.zeros(t.size, dtype=bool)
    for s in sources:
        dt = np.diff(s.t)
        if dt.size == 0:
            continue
        for i in np.flatnonzero(dt > GAP_STEPS * np.median(dt)):
            out |= (t > s.t[i]) & (t < s.t[i + 1])
    return out


def _controller_sets(log: DataFlash) -> list[ControllerSet]:
    """The rate controllers' outputs the log holds (servo_rate.py): the VTOL controller's RATE (ROut,
    POut and YOut times the tail sitter's gain scaling TSIT.Ss, AOut) and the fixed-wing PIDR, PIDP
    (P + I + D + FF + DFF)."""
    sets = []
    rate = log.table("RATE")
    if rate is not None and rate["TimeUS"].size > 2:
        t, i = np.unique(_seconds(rate["TimeUS"]), return_index=True)
        ss = np.ones(t.size)
        tsit = log.table("TSIT")
        if tsit is not None and tsit["TimeUS"].size > 1 and "Ss" in tsit:
            ts, j = np.unique(_seconds(tsit["TimeUS"]), return_index=True)
            ss = np.interp(t, ts, np.asarray(tsit["Ss"], dtype=float)[j])
        v = {c: np.asarray(rate[c], dtype=float)[i] for c in ("ROut", "POut", "YOut", "AOut")}
        sets.append(ControllerSet("RATE", t, np.stack([v["ROut"], v["POut"] * ss, v["YOut"] * ss, v["AOut"]],
                                                      axis=1)))
    pid = [log.table(n) for n in ("PIDR", "PIDP")]
    if all(x is not None and x["TimeUS"].size > 2 for x in pid):
        parts = []
        for x in pid:
            t, i = np.unique(_seconds(x["TimeUS"]), return_index=True)
            total = sum(np.asarray(x[c], dtype=float)[i] for c in ("P", "I", "D", "FF", "DFF") if c in x)
            parts.append((t, total))
        t0 = parts[0][0]
        sets.append(ControllerSet("PIDR, PIDP", t0, np.stack([parts[0][1], hold(t0, *parts[1])], axis=1)))
    return sets


def _servo_range(params: dict[str, float], pwm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each servo's PWM range: SERVOn_MIN .. SERVOn_MAX as the log's parameters say, else the range of its
    logged samples (a reconstruction never leaves what the autopilot can output)."""
    k = pwm.shape[1]
    lo = np.array([params.get(f"SERVO{i + 1}_MIN", np.min(pwm[:, i])) for i in range(k)])
    hi = np.array([params.get(f"SERVO{i + 1}_MAX", np.max(pwm[:, i])) for i in range(k)])
    return np.minimum(lo, pwm.min(axis=0)), np.maximum(hi, pwm.max(axis=0))


def _mixer_time(e: Exception, t: FloatArray) -> str:
    import re

    m = re.search(r"in sample (\d+)", str(e))
    return f"{t[int(m.group(1))]:.3f} s" if m and int(m.group(1)) < t.size else "?"
