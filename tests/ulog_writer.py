"""A small writer of PX4 ULog files (.ulg), following the ULog file format specification (PX4 user
guide, "ULog File Format", version 1), for the tests of tailsitter_fmu/logs: no ULog file that PyPI
carries (pyulog's sdists and wheels ship none of the sample logs its own tests use), so the tests
write one with the format's rules and read it with pyulog, PX4's own parser.

What it writes (all little endian):

- the header: the magic ``55 4c 6f 67 01 12 35``, version ``01``, the logging start time (uint64, us);
- the definitions section: the flag bits message ``B`` (first, 40 bytes, no flags set), one format
  message ``F`` per topic (``name:type field;type field;...``, the first field ``uint64_t timestamp``),
  information messages ``I`` (``sys_name`` ...) and initial parameters ``P``;
- the data section: one subscription ``A`` per topic (multi_id 0, msg_id) and then the data messages
  ``D`` (msg_id + the fields packed in their format's order) sorted by timestamp.

Every message is ``uint16 msg_size`` (without the 3-byte header), ``uint8 msg_type`` and the payload.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from tailsitter_fmu.flight.phases import CODES
from tailsitter_fmu.logs.common import quat_mul
from tailsitter_fmu.logs.px4 import Q_MC_FW

MAGIC = b"ULog\x01\x12\x35"
VERSION = 1
# ULog type -> (struct code, size)
TYPES = {"int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i", "uint32_t": "I",
         "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d", "bool": "?", "char": "c"}


def _field(spec: str) -> tuple[str, str, int]:
    """'float[4] q' -> ('float', 'q', 4)."""
    typ, name = spec.split()
    n = 1
    if "[" in typ:
        typ, rest = typ.split("[")
        n = int(rest.rstrip("]"))
    if typ not in TYPES:
        raise ValueError(f"unknown ULog type {typ!r}")
    return typ, name, n


def _message(kind: bytes, payload: bytes) -> bytes:
    if len(payload) > 0xFFFF:
        raise ValueError("a ULog message holds at most 65535 bytes")
    return struct.pack("<HB", len(payload), kind[0]) + payload


class Topic:
    """A uORB topic's format: its fields in order (``"uint64_t timestamp"`` first)."""

    def __init__(self, name: str, fields: Sequence[str]) -> None:
        self.name = name
        self.fields = [_field(f) for f in fields]
        if self.fields[0][:2] != ("uint64_t", "timestamp") or self.fields[0][2] != 1:
            raise ValueError(f"{name}: the first field must be uint64_t timestamp")
        self.struct = struct.Struct("<" + "".join(f"{n}{TYPES[t]}" if n > 1 else TYPES[t] for t, _, n in self.fields))

    def format_message(self) -> bytes:
        body = ";".join(f"{t}[{n}] {f}" if n > 1 else f"{t} {f}" for t, f, n in self.fields) + ";"
        return _message(b"F", f"{self.name}:{body}".encode("ascii"))

    def pack(self, values: Mapping[str, object]) -> bytes:
        flat: list[object] = []
        for t, f, n in self.fields:
            v = values.get(f, [0] * n if n > 1 else 0)
            vals = list(np.asarray(v).reshape(-1)) if n > 1 else [v]
            if len(vals) != n:
                raise ValueError(f"{self.name}.{f}: {len(vals)} values, the format has {n}")
            for x in vals:
                flat.append(bool(x) if t == "bool" else int(x) if t not in ("float", "double") else float(x))
        return self.struct.pack(*flat)


def write_ulog(path: str | Path, topics: Sequence[Topic], samples: Mapping[str, Sequence[Mapping[str, object]]],
               info: Mapping[str, str] | None = None, params: Mapping[str, float | int] | None = None,
               start_us: int = 0) -> Path:
    """A ULog file at ``path``: ``samples[topic name]`` lists the messages of each topic (field -> value,
    ``timestamp`` in us); ``params`` float or int32 initial parameters."""
    out = bytearray(MAGIC + bytes([VERSION]) + struct.pack("<Q", start_us))
    out += _message(b"B", bytes(8) + bytes(8) + struct.pack("<3Q", 0, 0, 0))
    for t in topics:
        out += t.format_message()
    for k, v in (info or {}).items():
        key = f"char[{len(v.encode())}] {k}".encode("ascii")
        out += _message(b"I", bytes([len(key)]) + key + v.encode())
    for k, v in (params or {}).items():
        key = (f"int32_t {k}" if isinstance(v, int) else f"float {k}").encode("ascii")
        val = struct.pack("<i", v) if isinstance(v, int) else struct.pack("<f", v)
        out += _message(b"P", bytes([len(key)]) + key + val)
    data: list[tuple[int, int, bytes]] = []
    for msg_id, t in enumerate(topics):
        out += _message(b"A", struct.pack("<BH", 0, msg_id) + t.name.encode("ascii"))
        for i, s in enumerate(samples.get(t.name, ())):
            data.append((int(s["timestamp"]), msg_id * 10**9 + i, _message(b"D", struct.pack("<H", msg_id) + t.pack(s))))
    for _, _, m in sorted(data, key=lambda x: (x[0], x[1])):
        out += m
    p = Path(path)
    p.write_bytes(bytes(out))
    return p


# --- a PX4 tail sitter's log of a flight of the FMU ------------------------------------------------

TOPICS = [
    Topic("vehicle_attitude", ["uint64_t timestamp", "uint64_t timestamp_sample", "float[4] q",
                               "float[4] delta_q_reset", "uint8_t quat_reset_counter"]),
    Topic("vehicle_local_position", ["uint64_t timestamp", "uint64_t timestamp_sample", "bool xy_valid",
                                     "bool z_valid", "bool v_xy_valid", "bool v_z_valid", "float x", "float y",
                                     "float z", "float vx", "float vy", "float vz", "double ref_lat",
                                     "double ref_lon", "float ref_alt"]),
    Topic("vehicle_angular_velocity", ["uint64_t timestamp", "uint64_t timestamp_sample", "float[3] xyz",
                                       "float[3] xyz_derivative"]),
    Topic("sensor_combined", ["uint64_t timestamp", "float[3] gyro_rad", "uint32_t gyro_integral_dt",
                              "int32_t accelerometer_timestamp_relative", "float[3] accelerometer_m_s2",
                              "uint32_t accelerometer_integral_dt", "uint8_t accelerometer_clipping",
                              "uint8_t gyro_clipping", "uint8_t accel_calibration_count",
                              "uint8_t gyro_calibration_count"]),
    Topic("actuator_motors", ["uint64_t timestamp", "uint64_t timestamp_sample", "uint16_t reversible_flags",
                              "float[12] control"]),
    Topic("actuator_servos", ["uint64_t timestamp", "uint64_t timestamp_sample", "float[8] control"]),
    Topic("vehicle_status", ["uint64_t timestamp", "uint64_t armed_time", "uint64_t takeoff_time",
                             "uint8_t arming_state", "uint8_t nav_state", "uint8_t vehicle_type", "bool is_vtol",
                             "bool is_vtol_tailsitter", "bool in_transition_mode", "bool in_transition_to_fw"]),
    Topic("airspeed_validated", ["uint64_t timestamp", "float indicated_airspeed_m_s",
                                 "float calibrated_airspeed_m_s", "float true_airspeed_m_s"]),
]


def _mc(v: np.ndarray) -> np.ndarray:
    """Fixed-wing body vectors (n, 3) of a tail sitter in PX4's multicopter frame."""
    return np.stack([v[:, 2], v[:, 1], -v[:, 0]], axis=-1)


def tailsitter_samples(fw: Mapping[str, np.ndarray], t0_us: int, logged: np.ndarray | None = None,
                       attitude_every: int = 1,
                       rates: np.ndarray | None = None) -> tuple[dict[str, list[dict]], np.ndarray]:
    """(samples of TOPICS, the multicopter-frame quaternions) of a flight of the FMU (result columns
    ``fw``) as a PX4 tail sitter logs it: the attitude in its multicopter frame, the rates and
    accelerations too, normalised actuator commands (motor 1 left, servo 1 left, a positive servo command
    trailing edge up: PX4's convention, the model's delta < 0), the VTOL state from
    the phases, timestamps ``t0_us`` + the flight's time.  ``logged``: the rows written (default
    all: a row left out is a sample lost); ``attitude_every``: the attitude and the position in every
    k-th written row only; ``rates``: (n, 3) body rates for vehicle_angular_velocity (default p, q, r)."""
    n = fw["time"].size
    rows = np.flatnonzero(np.ones(n, dtype=bool) if logged is None else logged)
    ts = (t0_us + np.round(fw["time"] * 1e6)).astype(np.int64)
    q_mc = quat_mul(np.stack([fw[f"quat_{c}"] for c in "wxyz"], axis=-1), Q_MC_FW * np.array([1, -1, -1, -1]))
    w_fw = np.stack([fw[k] for k in ("p", "q", "r")], axis=-1)
    w_mc = _mc(w_fw)
    wf_mc = w_mc if rates is None else _mc(np.asarray(rates, dtype=float))
    a_mc = _mc(np.stack([fw[f"accel_{c}"] for c in "xyz"], axis=-1))
    motors = np.full((n, 12), np.nan)
    motors[:, 0], motors[:, 1] = fw["omega1"] / -850.0, fw["omega2"] / 850.0
    servos = np.zeros((n, 8))
    servos[:, 0], servos[:, 1] = fw["delta1"] / -0.5, fw["delta2"] / -0.5
    samples: dict[str, list[dict]] = {t.name: [] for t in TOPICS}
    for j, i in enumerate(rows):
        t = int(ts[i])
        if j % attitude_every == 0:
            samples["vehicle_attitude"].append({"timestamp": t, "timestamp_sample": t, "q": q_mc[i]})
            samples["vehicle_local_position"].append({
                "timestamp": t, "timestamp_sample": t, "xy_valid": 1, "z_valid": 1, "v_xy_valid": 1, "v_z_valid": 1,
                "x": fw["pos_n"][i], "y": fw["pos_e"][i], "z": fw["pos_d"][i], "vx": fw["vel_n"][i],
                "vy": fw["vel_e"][i], "vz": fw["vel_d"][i], "ref_lat": 43.565, "ref_lon": 1.475, "ref_alt": 150.0})
        samples["vehicle_angular_velocity"].append({"timestamp": t, "timestamp_sample": t, "xyz": wf_mc[i]})
        samples["sensor_combined"].append({"timestamp": t, "gyro_rad": w_mc[i], "gyro_integral_dt": 10000,
                                           "accelerometer_m_s2": a_mc[i], "accelerometer_integral_dt": 10000})
        samples["actuator_motors"].append({"timestamp": t, "timestamp_sample": t, "control": motors[i]})
        samples["actuator_servos"].append({"timestamp": t, "timestamp_sample": t, "control": servos[i]})
        if j % 5 == 0:
            samples["airspeed_validated"].append({"timestamp": t, "indicated_airspeed_m_s": fw["airspeed"][i],
                                                  "calibrated_airspeed_m_s": fw["airspeed"][i],
                                                  "true_airspeed_m_s": fw["airspeed"][i]})
    ph = fw["phase"].astype(int)
    for i in range(n):
        if i % 50 and ph[i] == ph[i - 1]:
            continue   # PX4 publishes vehicle_status on a change and at 2 Hz
        p = ph[i]
        samples["vehicle_status"].append({
            "timestamp": int(ts[i]), "armed_time": t0_us - 1_000_000, "arming_state": 2, "nav_state": 3,
            "vehicle_type": 2 if p in (CODES["cruise"], CODES["back-transition"]) else 1, "is_vtol": 1,
            "is_vtol_tailsitter": 1, "in_transition_mode": int(p in (CODES["transition"], CODES["back-transition"])),
            "in_transition_to_fw": int(p == CODES["transition"])})
    return samples, q_mc
