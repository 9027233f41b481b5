"""The start-value file of an exported FMU (tailsitter_fmu/start_format.py): writing it, and reading it
back with the C reader's checks (fmu_src/fmu_start.c)."""

from __future__ import annotations

import hashlib
import math
import struct
import uuid
import zlib
from collections.abc import Mapping
from dataclasses import dataclass

from ..start_format import MAGIC, MAX_BYTES, MAX_TEXT, VERSION
from ..variables import VARIABLES, Variable

PARAMETER_VARIABLES: tuple[Variable, ...] = tuple(
    [v for v in VARIABLES if v.causality == "parameter" and v.type == "Real"]
    + [v for v in VARIABLES if v.causality == "parameter" and v.type == "Integer"])


class StartValuesError(ValueError):
    """A start-value file the FMU would refuse, or values that cannot be written."""


def _text(s: str) -> bytes:
    b = s.encode("ascii")
    if len(b) > MAX_TEXT:
        raise StartValuesError(f"{s[:40]!r}...: longer than {MAX_TEXT} bytes")
    return bytes([len(b)]) + b


def _entries(values: Mapping[str, float]) -> bytes:
    out = bytearray()
    for v in PARAMETER_VARIABLES:
        if v.name not in values:
            raise StartValuesError(f"no start value for parameter {v.name!r}")
        x = float(values[v.name])
        if not math.isfinite(x):
            raise StartValuesError(f"start value of {v.name} = {x!r} is not finite")
        if v.type == "Integer" and x != int(x):
            raise StartValuesError(f"start value of {v.name} = {x!r} is not an Integer")
        out += struct.pack("<cI", b"r" if v.type == "Real" else b"i", v.vr) + _text(v.name) + struct.pack("<d", x)
    return bytes(out)


def export_token(base_token: str, values: Mapping[str, float], fmi_version: int) -> str:
    """The exported FMU's GUID / instantiation token: a hash of the binary's token and the values (the
    same export gives the same token; other values give another one)."""
    h = hashlib.sha256(f"tailsitter-fmu export FMI {fmi_version}.0\n{base_token}\n".encode())
    h.update(_entries(values))
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"


def start_values_file(values: Mapping[str, float], base_token: str, token: str) -> bytes:
    """The file: every parameter's start value (``values`` has them all), for the binary ``base_token``
    and the modelDescription ``token``."""
    entries = _entries(values)
    body = MAGIC + struct.pack("<II", VERSION, len(PARAMETER_VARIABLES)) + _text(base_token) + _text(token) + entries
    out = body + struct.pack("<I", zlib.crc32(body) & 0xFFFFFFFF)
    if len(out) > MAX_BYTES:
        raise StartValuesError(f"{len(out)} bytes: more than the {MAX_BYTES} the FMU reads")
    return out


@dataclass(frozen=True)
class StartValues:
    base_token: str
    token: str
    values: dict[str, float]


def read_start_values(data: bytes) -> StartValues:
    """The file read back with fmu_start.c's structural checks (magic, CRC, version, tokens, every
    parameter in table order with its value reference and name, finite, integral Integers, nothing after)."""
    if len(data) < len(MAGIC) + 14 or data[:len(MAGIC)] != MAGIC:
        raise StartValuesError("not a start-value file (bad magic or truncated)")
    (crc,) = struct.unpack_from("<I", data, len(data) - 4)
    if crc != zlib.crc32(data[:-4]) & 0xFFFFFFFF:
        raise StartValuesError("checksum mismatch: the file is truncated or corrupted")
    version, count = struct.unpack_from("<II", data, len(MAGIC))
    if version != VERSION:
        raise StartValuesError(f"format version {version}, this package reads version {VERSION}")
    end, pos = len(data) - 4, len(MAGIC) + 8

    def text() -> str:
        nonlocal pos
        if pos + 1 > end or pos + 1 + data[pos] > end:
            raise StartValuesError("a text runs past the end of the file")
        n = data[pos]
        s = data[pos + 1:pos + 1 + n].decode("ascii", "replace")
        pos += 1 + n
        return s

    base, token = text(), text()
    if count != len(PARAMETER_VARIABLES):
        raise StartValuesError(f"{count} entries, the model has {len(PARAMETER_VARIABLES)} parameters")
    values: dict[str, float] = {}
    for k, v in enumerate(PARAMETER_VARIABLES, start=1):
        if pos + 5 > end:
            raise StartValuesError(f"entry {k} runs past the end of the file")
        kind, vr = struct.unpack_from("<cI", data, pos)
        pos += 5
        name = text()
        if pos + 8 > end:
            raise StartValuesError(f"entry {k} runs past the end of the file")
        (x,) = struct.unpack_from("<d", data, pos)
        pos += 8
        if kind != (b"r" if v.type == "Real" else b"i") or vr != v.vr or name != v.name:
            raise StartValuesError(f"entry {k} is {name!r} (value reference {vr}), the model's parameter {k} is "
                                   f"{v.name!r} (value reference {v.vr})")
        if not math.isfinite(x) or (v.type == "Integer" and x != int(x)):
            raise StartValuesError(f"start value of {v.name} = {x!r} is not {'an Integer' if v.type == 'Integer' else 'finite'}")
        values[name] = x
    if pos != end:
        raise StartValuesError(f"{end - pos} bytes after the last entry")
    return StartValues(base, token, values)
