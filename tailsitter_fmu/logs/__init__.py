"""Real flight logs as the columns of a result CSV of this project (docs/logs.md).

``read_log(path, mixer=None)`` reads an ArduPilot DataFlash log (``.bin``, pymavlink's DFReader) or a
PX4 ULog (``.ulg``, pyulog), chosen by the file's first bytes, and returns ``{column: array}`` on one
time base: ``time`` (s, the autopilot's clock since its boot), ``pos_n pos_e pos_d`` (m, NED from the
estimator's origin), ``vel_n vel_e vel_d`` (m/s), ``quat_w quat_x quat_y quat_z`` (body->NED,
Hamilton; the FMU's body axes x nose, y right wing, z belly), ``roll pitch yaw`` (rad, ZYX), ``p q r``
(rad/s, body), ``accel_x accel_y accel_z`` (m/s2, specific force, body), ``airspeed`` (m/s, when the
log has an airspeed sensor), ``omega1 omega2 delta1 delta2`` (the FMU's inputs from the servo or
actuator outputs through the mixer), ``phase`` (flight/phases.py codes), ``mode`` (the autopilot's own
flight mode number) and ``armed`` (0/1).  Anything it cannot read as such raises :class:`LogError`.

``read_log_info(path, mixer=None)`` gives the same columns and a :class:`LogInfo`: the autopilot's
parameters and the cutoff of the low-pass filter it applied to each IMU column before logging it.
"""

from __future__ import annotations

from pathlib import Path

from .common import COLUMNS, OPTIONAL_COLUMNS, FloatArray, LogError, LogInfo

__all__ = ["COLUMNS", "LogError", "LogInfo", "ULOG_MAGIC", "DATAFLASH_MAGIC", "log_kind", "read_log", "read_log_info"]

DATAFLASH_MAGIC = b"\xa3\x95\x80"
ULOG_MAGIC = b"ULog\x01\x12\x35"


def log_kind(head: bytes) -> str | None:
    """"bin" (ArduPilot DataFlash) or "ulg" (PX4 ULog) from a file's first bytes, else None."""
    if head.startswith(DATAFLASH_MAGIC):
        return "bin"
    if head.startswith(ULOG_MAGIC):
        return "ulg"
    return None


def _ordered(cols: dict[str, FloatArray]) -> dict[str, FloatArray]:
    return {k: cols[k] for k in (*COLUMNS, *OPTIONAL_COLUMNS) if k in cols}


def read_log(path: str | Path, mixer=None) -> dict[str, FloatArray]:
    """The columns of a flight log (module doc).  ``mixer``: how the servo/actuator outputs become
    omega1 omega2 delta1 delta2: for a .bin a :class:`tailsitter_fmu.sitl.mixer.Mixer` or the path of
    a mixer TOML file (default: the MAVion's SITL mixer); for a .ulg a
    :class:`tailsitter_fmu.logs.px4_mixer.ActuatorMap` or the path of its TOML file (default: the
    MAVion's, tailsitter_fmu/logs/data/px4-mavion.toml)."""
    return read_log_info(path, mixer)[0]


def read_log_info(path: str | Path, mixer=None) -> tuple[dict[str, FloatArray], LogInfo]:
    """The columns of a flight log (as :func:`read_log`) and what the log says about them (LogInfo)."""
    p = Path(path)
    try:
        with p.open("rb") as f:
            head = f.read(8)
    except FileNotFoundError:
        raise LogError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise LogError(f"{p}: is a directory, not a log file") from None
    except OSError as e:
        raise LogError(f"{p}: cannot read it: {e.strerror}") from None
    kind = log_kind(head)
    if kind == "bin":
        from ..sitl.mixer import Mixer, MixerError, load_mixer
        from .ardupilot import read_bin

        try:
            m = mixer if isinstance(mixer, Mixer) else load_mixer(mixer)
        except MixerError as e:
            raise LogError(str(e)) from None
        cols, info = read_bin(p, m)
        return _ordered(cols), info
    if kind == "ulg":
        from .px4 import read_ulg
        from .px4_mixer import ActuatorMap, load_actuator_map

        m = mixer if isinstance(mixer, ActuatorMap) else load_actuator_map(mixer)
        cols, info = read_ulg(p, m)
        return _ordered(cols), info
    if not head:
        raise LogError(f"{p}: the file is empty")
    raise LogError(f"{p}: neither an ArduPilot DataFlash log (.bin, starts with A3 95 80) nor a PX4 ULog "
                   "(.ulg, starts with 'ULog')")
