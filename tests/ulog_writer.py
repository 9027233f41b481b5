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
