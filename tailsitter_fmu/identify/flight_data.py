"""Flight columns to the samples of the equation-error fit: attitude, air velocity, rates, actuators,
measured specific force and angular acceleration, with one stated filter.

The columns are those of a result CSV of this project (the FMU's variable names) or of a log reader
(``tailsitter_fmu.logs.read_log``): ``time``, ``quat_w .. quat_z``, ``p, q, r``, ``omega1, omega2,
delta1, delta2``, the specific force ``accel_x .. accel_z`` (else it is differentiated from
``vel_n .. vel_d``), the velocity ``vel_n .. vel_d`` (else ``u, v, w``), ``wind_n .. wind_d`` where
known (else no wind).

**The filter.** A Savitzky-Golay filter of order 3 over ``window`` samples: its derivative
``D`` gives the angular acceleration from the rates, its smoother ``S`` is applied to the measured
specific force and to the model's alike.  ``D`` is exactly a weighted mean of the angular
acceleration over the window's intervals (``D w_k = sum_i K_i h mean(dw/dt on interval k+i)``, with
``K`` the running sums of D's coefficients), so the model's angular acceleration is averaged with the
same weights over the same intervals: the two sides of the moment equation see the same filter.

**Inputs held over a step.** In a result of this project the inputs are held over each
communication step (zero-order hold), so the actuators and the wind jump at the samples.  The
columns say how: ``*_act`` (what acts on the airframe in the row's outputs) equals the row's
command (the scenario runner sets the inputs, then records), or the previous row's
(``simulation.simulate`` records, then sets), or neither (actuator lags: continuous).  The model's
angular acceleration on an interval is then the trapezoid of its values at the interval's two ends
with the interval's own input (the right limit at its start, the left limit at its end), and the
specific force is modelled with the inputs of the row's outputs.  A log's actuators and wind are
taken as continuous samples: its commands act at once, or, with the given ``actuator_dynamics = 1``,
through the FMU's actuator model (log_model.py); without ``ground_force`` the samples on the ground
are told by the log's phase and by the vehicle at rest on less thrust than its weight (log_model.py).

**Logs** (:func:`read_flight`) are resampled onto one uniform grid (resample.py), their IMU columns
advanced by the delay of the autopilot's low-pass filter.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import bounds, log_model
from .catalog import IdentificationError
from .regressors import Flow
from .resample import FlightColumns, evenly_spaced, lowpass_delay, resample

ACTUATORS = ("omega1", "omega2", "delta1", "delta2")
WIND = ("wind_n", "wind_e", "wind_d")
REQUIRED = ("time", "quat_w", "quat_x", "quat_y", "quat_z", "p", "q", "r") + ACTUATORS
ORDER = 3
DEFAULT_WINDOW = 0.05   # s


@dataclass(frozen=True)
class FlightSamples:
    source: str
    time: np.ndarray            # (N,)
    h: float                    # sample interval
    omega: np.ndarray           # (N, 3) body rates
    accel: np.ndarray           # (N, 3) measured specific force at the CG, body axes; see velocity_force
    flow_out: Flow              # the flow of the specific-force samples
    flow_minus: Flow            # left limits at the samples (the moment trapezoid)
    flow_plus: Flow             # right limits
    valid: np.ndarray           # (N,) bool: rows the fit uses
    window: int                 # filter window, samples (odd)
    D: np.ndarray               # (window,) derivative coefficients (dot with x[k-H .. k+H])
    S: np.ndarray               # (window,) smoothing coefficients
    K: np.ndarray               # (window-1,) interval weights of D (times h: sum 1), intervals k-H .. k+H-1
    notes: tuple[str, ...]
    R: np.ndarray               # (N, 3, 3) body -> NED
    velocity_force: bool        # no accelerometer: accel is R^T (D[vel] - g), already filtered by D

    @property
    def n(self) -> int:
        return int(self.time.size)


def rotation(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) body -> NED rotation of the (normalised) Hamilton quaternions (N, 4), as the FMU's."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, a, b, c = q.T
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (b * b + c * c); R[:, 0, 1] = 2 * (a * b - w * c); R[:, 0, 2] = 2 * (a * c + w * b)
    R[:, 1, 0] = 2 * (a * b + w * c); R[:, 1, 1] = 1 - 2 * (a * a + c * c); R[:, 1, 2] = 2 * (b * c - w * a)
    R[:, 2, 0] = 2 * (a * c - w * b); R[:, 2, 1] = 2 * (b * c + w * a); R[:, 2, 2] = 1 - 2 * (a * a + b * b)
    return R


def savgol(window: int, order: int, deriv: int, h: float) -> np.ndarray:
    """Savitzky-Golay coefficients (dot with x[k-H .. k+H]): the ``deriv``-th derivative at the centre
    of the least-squares polynomial of degree ``order`` through the window (scipy.signal.savgol_coeffs'
    values; scipy.signal itself takes seconds to import)."""
    H = window // 2
    j = np.arange(-H, H + 1, dtype=float)
    V = j[:, None] ** np.arange(order + 1)[None, :]
    row = np.linalg.solve(V.T @ V, V.T)[deriv]
    return row * math.factorial(deriv) / h ** deriv


def filters(window: int, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(D, S, K) of the module doc for an odd window of samples."""
    D = savgol(window, ORDER, 1, h)
    S = savgol(window, ORDER, 0, h)
    H = window // 2
    c = D[H + 1:]                                   # c_1 .. c_H (D is antisymmetric)
    tail = np.cumsum(c[::-1])[::-1]                 # tail[j-1] = sum_{j' >= j} c_j'
    K = np.concatenate([tail[::-1], tail]) * h      # intervals i = -H .. H-1
    return D, S, K


def apply(coef: np.ndarray, x: np.ndarray) -> np.ndarray:
    """sum_j coef_j x[k - H + j] along axis 0 for every k with a full window (others 0)."""
    H = coef.size // 2
    out = np.zeros(x.shape, dtype=np.result_type(x, coef))
    n = x.shape[0]
    for j, cj in enumerate(coef):
        out[H:n - H] += cj * x[j:n - 2 * H + j]
    return out


def apply_intervals(K: np.ndarray, I: np.ndarray, n: int) -> np.ndarray:
    """sum_i K_i I[k + i], i = -H .. H-1, for interval values I (n-1, ...) at every node k with a full
    window (others 0)."""
    H = K.size // 2
    out = np.zeros((n,) + I.shape[1:], dtype=np.result_type(I, K))
    for idx, kk in enumerate(K):
        i = idx - H
        out[H:n - H] += kk * I[H + i:n - H + i]
    return out


def _col(cols: Mapping[str, np.ndarray], name: str) -> np.ndarray:
    return np.asarray(cols[name], dtype=float)


def _stack(cols: Mapping[str, np.ndarray], names: tuple[str, ...] | list[str]) -> np.ndarray:
    return np.stack([_col(cols, n) for n in names], axis=1)


def _limits(cols: Mapping[str, np.ndarray], params: Mapping[str, float],
            h: float) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """(kind, actuators acting in the row's outputs, left limits, right limits); kind: "runner",
    "simulate" (inputs held over each step, recorded after / before they were set), "lags" (a
    project's result with actuator dynamics), "log" (continuous samples acting at once) or "log-lags"
    (continuous commands through the given actuator dynamics)."""
    cmd = _stack(cols, ACTUATORS)
    if not all(f"{a}_act" in cols for a in ACTUATORS):
        if int(params.get("actuator_dynamics", 0)) == 1:
            act = log_model.acting(cmd, h, params)
            return "log-lags", act, act, act
        return "log", cmd, cmd, cmd
    act = _stack(cols, [f"{a}_act" for a in ACTUATORS])
    lim = np.array([params["omega_max"]] * 2 + [params["delta_max"]] * 2)
    sat = np.clip(cmd, -lim, lim)
    tol = 1e-12 * np.maximum(np.abs(sat), 1.0)
    prev = np.vstack([act[:1], act[:-1]])
    if np.all(np.abs(act - sat) <= tol):
        return "runner", act, prev, act
    if np.all(np.abs(act[1:] - sat[:-1]) <= tol[:-1]):
        return "simulate", act, act, sat
    return "lags", act, act, act


KIND_NOTES = {
    "runner": "inputs held over each step (the rows recorded after the inputs were set): moment trapezoid per step",
    "simulate": "inputs held over each step (the rows recorded before the inputs were set): moment trapezoid per step",
    "lags": "actuators with dynamics (the lag states *_act, continuous), with the propellers' spin-up torque",
    "log": "actuators taken as continuous samples acting at once (the given actuator_dynamics = 0; a vehicle with "
           "lags: --set actuator_dynamics=1 and its tau_omega, tau_delta, delta_rate_max)",
    "log-lags": "actuators: the logged commands through the given actuator dynamics (tau_omega {tau_omega:g} s, "
                "tau_delta {tau_delta:g} s, elevon rate limit {delta_rate_max:g} rad/s), with the propellers' "
                "spin-up torque",
}
LOG_KINDS = ("log", "log-lags")


def samples(cols: Mapping[str, np.ndarray], params: Mapping[str, float], window_s: float = DEFAULT_WINDOW,
            t0: float | None = None, t1: float | None = None, source: str = "the flight") -> FlightSamples:
    """The samples of a flight (module doc); ``params`` give omega_max, delta_max, imu_*, g."""
    missing = [c for c in REQUIRED if c not in cols]
    if missing:
        raise IdentificationError(f"{source}: missing column(s) {', '.join(missing)} (a flight needs "
                                  f"{', '.join(REQUIRED)}, accel_x..z or vel_n..d; docs/identification.md)")
    t = _col(cols, "time")
    n = t.size
    if n < 20:
        raise IdentificationError(f"{source}: {n} samples are too few for a flight fit")
    optional = (("vel_n", "vel_e", "vel_d", "u", "v", "w", "accel_x", "accel_y", "accel_z") + WIND
                + ("airspeed", "ground_force", "phase", "log_gap") + tuple(f"{a}_act" for a in ACTUATORS)
                + tuple(f"{a}_alt" for a in ACTUATORS))
    used = REQUIRED + tuple(c for c in optional if c in cols)
    for name in used:
        x = _col(cols, name)
        if x.shape != t.shape:
            raise IdentificationError(f"{source}: column {name} has {x.size} samples, time has {t.size}")
        bad = np.nonzero(~np.isfinite(x))[0]
        if bad.size:
            raise IdentificationError(f"{source}: column {name} is not finite at t = {t[bad[0]]:g} s "
                                      f"({bad.size} samples)")
    bounds.check_flight(cols, t, source)
    dt = np.diff(t)
    h = float(np.median(dt))
    if not h > 0.0 or np.any(dt <= 0.0):
        raise IdentificationError(f"{source}: time must increase strictly (it does not at t = "
                                  f"{t[1 + int(np.argmin(dt))]:g} s)")
    if not evenly_spaced(t):
        raise IdentificationError(f"{source}: the samples are not evenly spaced (steps from {dt.min():g} to "
                                  f"{dt.max():g} s); resample them onto one rate first (identify.resample)")
    window = max(5, int(round(window_s / h)) | 1)
    if window >= n // 2:
        raise IdentificationError(f"{source}: a filter window of {window} samples needs a longer flight")
    D, S, K = filters(window, h)
    notes = [f"filter: Savitzky-Golay, order {ORDER}, {window} samples ({window * h:.4g} s)"]
    notes += [f"{source}: {n}" for n in getattr(cols, "notes", ())]
    R = rotation(_stack(cols, ("quat_w", "quat_x", "quat_y", "quat_z")))
    om = _stack(cols, ("p", "q", "r"))
    if all(c in cols for c in ("vel_n", "vel_e", "vel_d")):
        vel = _stack(cols, ("vel_n", "vel_e", "vel_d"))
    elif all(c in cols for c in ("u", "v", "w")):
        vel = np.einsum("kij,kj->ki", R, _stack(cols, ("u", "v", "w")))
    else:
        raise IdentificationError(f"{source}: no velocity (vel_n, vel_e, vel_d or u, v, w)")
    kind, out_u, u_minus, u_plus = _limits(cols, params, h)
    notes.append(KIND_NOTES[kind].format(**{k: params.get(k, math.nan) for k in
                                            ("tau_omega", "tau_delta", "delta_rate_max")}))
    if all(c in cols for c in WIND):
        wind = _stack(cols, WIND)
        wprev = np.vstack([wind[:1], wind[:-1]])
        wind_out = wprev if kind == "simulate" else wind
        if kind not in LOG_KINDS and "airspeed" in cols and np.any(wind != wprev):   # the airspeed output tells
            def err(wd: np.ndarray) -> float:
                va = np.einsum("kji,kj->ki", R, vel - wd)
                return np.max(np.abs(np.linalg.norm(va, axis=1) - _col(cols, "airspeed")))
            wind_out = wind if err(wind) <= err(wprev) else wprev
        wind_minus, wind_plus = (wind, wind) if kind in LOG_KINDS else (wprev, wind)
    else:
        wind = wind_out = wind_minus = wind_plus = np.zeros((n, 3))
        notes.append("no wind columns: the air velocity is the inertial velocity (a wind would bias the estimates)")

    def flow(u: np.ndarray, wd: np.ndarray, rate: np.ndarray | None) -> Flow:
        return Flow(np.einsum("kji,kj->ki", R, vel - wd), om, u[:, :2].copy(), u[:, 2:].copy(), rate)

    rate = apply(D, out_u[:, :2]) if kind in ("lags",) + LOG_KINDS else None
    if all(c in cols for c in ("accel_x", "accel_y", "accel_z")):
        acc = _stack(cols, ("accel_x", "accel_y", "accel_z"))
        r_imu = np.array([params.get("imu_x", 0.0), params.get("imu_y", 0.0), params.get("imu_z", 0.0)])
        if np.any(r_imu != 0.0):
            wd = apply(D, om)
            acc = acc - np.cross(wd, r_imu) - np.cross(om, np.cross(om, r_imu))
            notes.append(f"specific force moved from the IMU at {r_imu.tolist()} m to the CG")
    else:
        acc = np.einsum("kji,kj->ki", R, apply(D, vel) - np.array([0.0, 0.0, params["g"]]))
        notes.append("no accel columns: specific force from the differentiated velocity (the model's force "
                     "through the same derivative filter, in NED axes, then in the sample's body axes)")
    valid = np.zeros(n, dtype=bool)
    H = window // 2
    valid[H:n - H] = True
    if t0 is not None:
        valid &= t >= t0
    if t1 is not None:
        valid &= t <= t1
    if "ground_force" in cols:
        touching = _col(cols, "ground_force") > 0.0
        how = "on or near the ground"
    else:
        touching = log_model.on_ground(cols, out_u[:, :2], vel, h, params)
        how = (f"on the ground (the log's ground phase, or at rest on less than {log_model.REST_THRUST:.0%} of the "
               f"weight in thrust) or within {log_model.GROUND_MARGIN:g} s of it")
    if touching.any():
        near = np.convolve(touching.astype(float), np.ones(window), mode="same") > 0.0
        if np.any(near & valid):
            notes.append(f"{int(np.count_nonzero(near & valid))} samples {how} left out")
        valid &= ~near
    if "log_gap" in cols:
        gap = _col(cols, "log_gap") > 0.0
        near = np.convolve(gap.astype(float), np.ones(window), mode="same") > 0.0
        if np.any(near & valid):
            notes.append(f"{int(np.count_nonzero(near & valid))} samples in or near gaps of the log (messages the "
                         "autopilot dropped) left out")
        valid &= ~near
    if np.count_nonzero(valid) < 20:
        raise IdentificationError(f"{source}: only {int(np.count_nonzero(valid))} samples in the air within the "
                                  "time range: nothing to fit")
    f_minus = flow(u_minus, wind_minus, rate)
    f_plus = f_minus if u_plus is u_minus and wind_plus is wind_minus else flow(u_plus, wind_plus, rate)
    f_out = (f_minus if out_u is u_minus and wind_out is wind_minus else
             f_plus if out_u is u_plus and wind_out is wind_plus else flow(out_u, wind_out, rate))
    return FlightSamples(source, t, h, om, acc, f_out, f_minus, f_plus, valid, window, D, S, K, tuple(notes), R,
                         not all(c in cols for c in ("accel_x", "accel_y", "accel_z")))


def _log_mixer(log: Path, mixer: object) -> object:
    """The mixer of a log, loaded here (a file: the SITL bridge's mixer for a .bin, the PX4 actuator map
    for a .ulg, told by the log's first bytes, else its suffix) so that a bad mixer file is reported as
    the mixer's, not the log's."""
    if mixer is None or not isinstance(mixer, (str, Path)):
        return mixer
    from ..logs import log_kind

    try:
        with log.open("rb") as f:
            kind = log_kind(f.read(8)) or log.suffix.lower().lstrip(".")
    except OSError:
        kind = log.suffix.lower().lstrip(".")
    try:
        if kind == "ulg":
            from ..logs.px4_mixer import load_actuator_map

            return load_actuator_map(mixer)
        from ..sitl.mixer import load_mixer

        return load_mixer(mixer)
    except (ValueError, OSError) as e:
        text = str(e)
        raise IdentificationError(text if str(mixer) in text else f"--mixer {str(mixer)!r}: {text}") from None


SLOW_ACTUATOR_LOG_HZ = 50.0   # a log with its actuator outputs slower than this gets a note in the report
LOOP_SHARE = 0.9              # reconstructed at the loop rate over this share of the log: no warning


def actuator_notes(info) -> tuple[str, ...]:  # info: logs.LogInfo
    """What the report says about how a log's actuator outputs were known between their samples."""
    if not info.actuator_hz < SLOW_ACTUATOR_LOG_HZ:
        return ()
    rec, lin = info.actuator_check_us
    done = (f"between its samples reconstructed at the loop rate ({info.loop_hz:.3g} Hz) from the rate controllers' "
            f"outputs ({', '.join(info.actuator_sources)}) over {100 * info.actuator_loop_share:.0f} % of the log "
            f"(logs/servo_rate.py: each sample predicted from its neighbours to {rec:.3g} us rms, {lin:.3g} us by "
            "linear interpolation)") if info.actuator_loop_share > 0.0 else "interpolated linearly between its samples"
    if info.actuator_loop_share >= LOOP_SHARE:
        return (f"the log holds the servo outputs at {info.actuator_hz:.3g} Hz (RCOU), {done}",)
    return (f"the log holds the servo outputs at {info.actuator_hz:.3g} Hz only (RCOU), {done}: elsewhere they are "
            "interpolated, an error the intervals contain only in part (the jackknife's, the other history between "
            "the samples), "
            "so that the estimates the actuators' fast motions determine (the roll axis: Jxx, phi_mw_p, km; the "
            "lift's split Cla, xi_f) can be off by more than their intervals. Log the rate controllers' outputs at "
            "the loop rate (ArduPlane: LOG_BITMASK bit 20, docs/logs.md)",)


def read_flight(path: str | Path, mixer: object = None, rate: float | None = None) -> FlightColumns:
    """The columns of a flight file on a uniform time grid: a CSV (a result of this project, or any CSV
    with its column names) read here, used at its own samples when they are evenly spaced and ``rate``
    is None, else resampled; an ArduPilot ``.bin`` or a PX4 ``.ulg`` log through
    ``tailsitter_fmu.logs.read_log_info`` (``mixer``: its actuator mapping, a file or None for the
    MAVion's), resampled onto ``rate`` (None: the median rate of its IMU samples) with its IMU
    columns advanced by the delay of the autopilot's low-pass filter (resample.py)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if not p.is_file():
        raise IdentificationError(f"flight log {str(p)!r} does not exist")
    if suffix == ".csv":
        from .result_csv import read_columns

        if mixer is not None:
            raise IdentificationError(f"{str(p)!r}: a mixer turns a log's servo outputs into the FMU's inputs; a "
                                      "CSV has the inputs as columns already (the mixer is for .bin and .ulg logs)")
        cols = read_columns(p)
        if "time" in cols and (rate is not None or not evenly_spaced(cols["time"])):
            return resample(cols, rate, source=str(p))
        return FlightColumns(cols)
    if suffix in (".bin", ".ulg"):
        from ..logs import read_log_info

        mapping = _log_mixer(p, mixer)
        try:
            cols, info = read_log_info(p, mixer=mapping)
        except (ValueError, OSError) as e:
            raise IdentificationError(f"cannot read the log {str(p)!r}: {e}") from None
        delays = {c: lowpass_delay(hz) for c, hz in info.lowpass_hz.items()}
        out = resample(cols, rate, delays, source=str(p))
        if not delays:
            out.notes += ("the log names no low-pass filter of its IMU columns: they are taken as undelayed",)
        out.notes += actuator_notes(info)
        return out
    raise IdentificationError(f"flight log {str(p)!r}: unknown kind {suffix or '(no suffix)'!r} (a .csv result, "
                              "an ArduPilot .bin or a PX4 .ulg)")
