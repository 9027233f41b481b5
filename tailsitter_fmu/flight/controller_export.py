"""The controller FMU's data file (``resources/controller.dat``, docs/controller_fmu.md): the Python
design of ``flight/control.py`` (trim table, gain schedule, limits, heading law) and the reference
profiles of scenarios, written for the C law of ``fmu_src/ctl_law.c``; and a controller FMU with
another data file, made from a built one without a compiler.

Format, version 2 (all integers and floats little-endian; version 1, without the profiles'
``vane_offset`` column and ``profile.k.plant``, is refused: the heading law would fly another reference)::

    magic "TSCTLDAT" | u32 version | u32 number of blocks | blocks | u32 CRC-32 of everything before
    block: u8 kind ('d': float64 table, 's': UTF-8 text) | u8 name length | name | u32 rows | u32 cols
           | rows x cols float64 (row-major) for 'd', rows bytes for 's' (cols = 1)

Blocks: ``vehicle`` (1 x N, the vehicle parameters the law was designed on) with ``vehicle.names``,
``settings`` (1 x 14, SETTINGS) with ``settings.names``, ``trim`` (n x 4: V, theta, omega, delta),
``gains`` (n x 61: V, then K row-major 4 x 15), ``profile.1`` ... ``profile.P`` (rows x 15,
PROFILE_COLUMNS) each with ``profile.k.name`` and ``profile.k.plant`` (the TailSitter parameters beyond
the vehicle that the profile's scenario sets, ``name=value`` separated by commas, e.g. the mission's
``actuator_dynamics=1,ground_contact=1``: for the system files, not read by the C law), and the texts
``plant_guid`` and ``description``.
"""

from __future__ import annotations

import io
import math
import re
import struct
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..controller_format import MAGIC, MAX_BYTES, MAX_PROFILES, PROFILE_COLUMNS, RESOURCE, SETTINGS, VERSION
from ..files import atomic_open
from ..variables import BY_NAME, INITIAL_STATE_PARAMETERS, VEHICLE_PARAMETERS
from .control import NZ, Controller, GainSchedule
from .heading import HeadingLaw
from .plan import Plan
from .settings import Scenario



class ControllerDataError(ValueError):
    """A data file that the controller FMU would refuse, or a design that cannot be written."""


@dataclass(frozen=True)
class Profile:
    """A reference profile: the plan of a scenario at its communication points (PROFILE_COLUMNS)."""

    name: str
    rows: np.ndarray  # (n, 15)
    plant: dict[str, float | int] = field(default_factory=dict)  # the plant settings beyond the vehicle


@dataclass(frozen=True)
class ControllerData:
    """A data file, read back (``read``)."""

    vehicle: dict[str, float]
    settings: dict[str, float]
    trim: np.ndarray
    gains: np.ndarray
    profiles: tuple[Profile, ...]
    plant_guid: str
    description: str

    @property
    def V(self) -> np.ndarray:
        return self.gains[:, 0]

    @property
    def K(self) -> np.ndarray:
        return self.gains[:, 1:].reshape(-1, 4, NZ)


def plant_settings(params: Mapping[str, float | int]) -> dict[str, float | int]:
    """The TailSitter parameters of ``params`` beyond the vehicle and the initial state that differ from
    the FMU's defaults (the actuator dynamics, the ground, the solver ...): what a profile's flight
    needs besides the design."""
    out: dict[str, float | int] = {}
    for k, v in params.items():
        var = BY_NAME.get(k)
        if var is None or var.causality != "parameter" or k in VEHICLE_PARAMETERS or k in INITIAL_STATE_PARAMETERS:
            continue
        val = int(v) if var.type == "Integer" else float(v)
        if val != var.start:
            out[k] = val
    return out


def profile(sc: Scenario, pl: Plan, params: Mapping[str, float | int] | None = None) -> Profile:
    """The profile of a scenario's plan: what the Python runner hands its controller at every step;
    ``params`` (the simulated vehicle, default the scenario's) give its plant settings."""
    rows = np.column_stack([pl.t, pl.pos, pl.vel, pl.acc, pl.yaw, pl.yaw_rate, pl.vane_offset, pl.cut.astype(float),
                            np.asarray(pl.phase, dtype=float)])
    name = sc.common.name or sc.kind
    return Profile(name=name[:47], rows=np.ascontiguousarray(rows, dtype=float),
                   plant=plant_settings(sc.params() if params is None else params))


def _plant_text(plant: Mapping[str, float | int]) -> str:
    return ",".join(f"{k}={v!r}" for k, v in plant.items())


def _plant_parse(text: str) -> dict[str, float | int]:
    out: dict[str, float | int] = {}
    for item in filter(None, text.split(",")):
        k, _, v = item.partition("=")
        var = BY_NAME.get(k)
        if var is None or var.causality != "parameter":
            raise ControllerDataError(f"profile plant settings: {k!r} is not a TailSitter parameter")
        try:
            out[k] = int(v) if var.type == "Integer" else float(v)
        except ValueError:
            raise ControllerDataError(f"profile plant settings: {k} = {v!r} is not a number") from None
        if not math.isfinite(out[k]):
            raise ControllerDataError(f"profile plant settings: {k} = {v} is not finite")
    return out


def settings_of(ctl: Controller) -> dict[str, float]:
    law: HeadingLaw = ctl.heading.law
    return {"omega_min": ctl.omega_min, "wind_tau": ctl.wind_tau, "position_clip": ctl.position_clip,
            "integral_clip": ctl.integral_clip, "weathervane": 1.0 if law.weathervane else 0.0,
            "engage_speed": law.engage_speed, "release_speed": law.release_speed, "dead_band_deg": law.dead_band_deg,
            "max_rate_deg": law.max_rate_deg, "max_accel_deg": law.max_accel_deg,
            "time_constant": law.time_constant, "wind_filter": law.wind_filter, "blend_start": law.blend_start,
            "blend_end": law.blend_end}


def _block_d(name: str, a: np.ndarray) -> bytes:
    a = np.ascontiguousarray(np.atleast_2d(np.asarray(a, dtype=float)))
    if not np.all(np.isfinite(a)):
        i = int(np.flatnonzero(~np.isfinite(a.ravel()))[0])
        raise ControllerDataError(f"table {name!r}: row {i // a.shape[1] + 1}, column {i % a.shape[1] + 1} is not "
                                  f"finite ({a.ravel()[i]!r})")
    nb = name.encode()
    return struct.pack("<cB", b"d", len(nb)) + nb + struct.pack("<II", *a.shape) + a.astype("<f8").tobytes()


def _block_s(name: str, text: str) -> bytes:
    nb, tb = name.encode(), text.encode("utf-8")
    return struct.pack("<cB", b"s", len(nb)) + nb + struct.pack("<II", len(tb), 1) + tb


def controller_data(ctl: Controller, profiles: Sequence[Profile], plant_guid: str = "",
                    description: str = "") -> bytes:
    """The data file of the Python controller ``ctl`` (its schedule, limits and heading law: the law
    the C controller then flies) with the reference ``profiles`` (profile k = profiles[k - 1])."""
    if len(profiles) > MAX_PROFILES:
        raise ControllerDataError(f"{len(profiles)} profiles: at most {MAX_PROFILES}")
    sched: GainSchedule = ctl.schedule
    p: Mapping[str, float] = ctl.ftrim._p
    s = settings_of(ctl)
    blocks = [
        _block_s("vehicle.names", ",".join(VEHICLE_PARAMETERS)),
        _block_d("vehicle", [[float(p[k]) for k in VEHICLE_PARAMETERS]]),
        _block_s("settings.names", ",".join(SETTINGS)),
        _block_d("settings", [[float(s[k]) for k in SETTINGS]]),
        _block_d("trim", np.column_stack([sched.trim.V, sched.trim.theta, sched.trim.omega, sched.trim.delta])),
        _block_d("gains", np.column_stack([sched.V, sched.K.reshape(len(sched.V), -1)])),
    ]
    for k, prof in enumerate(profiles, start=1):
        rows = np.asarray(prof.rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != len(PROFILE_COLUMNS) or rows.shape[0] < 1:
            raise ControllerDataError(f"profile {k} ({prof.name}): shape {rows.shape}, expected (n, "
                                      f"{len(PROFILE_COLUMNS)})")
        if rows.shape[0] > 1 and not np.all(np.diff(rows[:, 0]) > 0):
            raise ControllerDataError(f"profile {k} ({prof.name}): the times must increase")
        blocks += [_block_d(f"profile.{k}", rows), _block_s(f"profile.{k}.name", prof.name),
                   _block_s(f"profile.{k}.plant", _plant_text(prof.plant))]
    blocks += [_block_s("plant_guid", plant_guid), _block_s("description", description)]
    body = MAGIC + struct.pack("<II", VERSION, len(blocks)) + b"".join(blocks)
    out = body + struct.pack("<I", zlib.crc32(body) & 0xFFFFFFFF)
    if len(out) > MAX_BYTES:
        raise ControllerDataError(f"{len(out)} bytes: more than the {MAX_BYTES} a controller reads")
    return out


_TEXT_BLOCK = re.compile(r"(vehicle|settings)\.names|profile\.[1-9][0-9]*\.(name|plant)|plant_guid|description")
_TABLE_BLOCK = re.compile(r"vehicle|settings|trim|gains|profile\.[1-9][0-9]*")


def _blocks(data: bytes) -> dict[str, np.ndarray | str]:
    """The blocks of a data file, with the C reader's structural checks: magic, version, CRC, block
    kinds and names, no block past the end, no trailing bytes, no duplicate."""
    if len(data) < 20 or data[:8] != MAGIC:
        raise ControllerDataError("not a controller data file (bad magic or truncated)")
    (crc,) = struct.unpack_from("<I", data, len(data) - 4)
    if crc != zlib.crc32(data[:-4]) & 0xFFFFFFFF:
        raise ControllerDataError("checksum mismatch: the file is truncated or corrupted")
    version, n = struct.unpack_from("<II", data, 8)
    if version != VERSION:
        raise ControllerDataError(f"format version {version}, this package reads version {VERSION}")
    end, pos, blocks = len(data) - 4, 16, {}
    for _ in range(n):
        if pos + 2 > end:
            raise ControllerDataError("a block runs past the end of the file")
        kind, nl = struct.unpack_from("<cB", data, pos)
        if pos + 10 + nl > end:
            raise ControllerDataError("a block runs past the end of the file")
        try:
            name = data[pos + 2:pos + 2 + nl].decode("ascii")
        except UnicodeDecodeError:
            raise ControllerDataError("a block name is not ASCII") from None
        rows, cols = struct.unpack_from("<II", data, pos + 2 + nl)
        pos += 10 + nl
        size = rows * cols * 8 if kind == b"d" else rows
        if pos + size > end:
            raise ControllerDataError(f"block {name!r} runs past the end of the file")
        if name in blocks:
            raise ControllerDataError(f"duplicate block {name!r}")
        raw = data[pos:pos + size]
        if kind == b"d" and _TABLE_BLOCK.fullmatch(name):
            blocks[name] = np.frombuffer(raw, "<f8").reshape(rows, cols).copy()
        elif kind == b"s" and _TEXT_BLOCK.fullmatch(name):
            try:
                blocks[name] = raw.decode("utf-8")
            except UnicodeDecodeError:
                raise ControllerDataError(f"block {name!r} is not UTF-8 text") from None
        elif _TABLE_BLOCK.fullmatch(name) or _TEXT_BLOCK.fullmatch(name):
            raise ControllerDataError(f"block {name!r} must be a {'table' if _TABLE_BLOCK.fullmatch(name) else 'text'}")
        else:
            raise ControllerDataError(f"unknown block {name!r}")
        pos += size
    if pos != end:
        raise ControllerDataError(f"{end - pos} bytes after the last block")
    return blocks


def _table(blocks: Mapping[str, object], name: str, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    t = blocks.get(name)
    if not isinstance(t, np.ndarray):
        raise ControllerDataError(f"no table {name!r}")
    if (rows is not None and t.shape[0] != rows) or (cols is not None and t.shape[1] != cols) or t.shape[0] < 1:
        raise ControllerDataError(f"table {name!r} is {t.shape[0]} x {t.shape[1]}")
    bad = np.argwhere(~np.isfinite(t))
    if bad.size:
        i, j = bad[0]
        raise ControllerDataError(f"table {name!r}: row {i + 1}, column {j + 1} is not finite")
    return t


def read(data: bytes) -> ControllerData:
    """Parses a data file with the C reader's structural checks (magic, version, CRC, block kinds and
    names, shapes, finite values, increasing airspeeds and times, cut 0 or 1); the vehicle and the
    heading law's rules are the FMU's to check (fmi2Instantiate refuses them, naming them)."""
    blocks = _blocks(data)
    names_text = blocks.get("vehicle.names")
    if not isinstance(names_text, str):
        raise ControllerDataError("no text 'vehicle.names'")
    names = names_text.split(",")
    if names != list(VEHICLE_PARAMETERS):
        missing = [k for k in VEHICLE_PARAMETERS if k not in names]
        raise ControllerDataError(f"'vehicle.names' does not list {missing[0]}" if missing
                                  else "'vehicle.names' is not this package's vehicle table (order, extras)")
    vehicle = _table(blocks, "vehicle", 1, len(names))
    settings_names = str(blocks.get("settings.names", "")).split(",")
    if settings_names != list(SETTINGS):
        raise ControllerDataError(f"'settings.names' is not {','.join(SETTINGS)}")
    settings = _table(blocks, "settings", 1, len(SETTINGS))
    trim, gains = _table(blocks, "trim", None, 4), _table(blocks, "gains", None, 1 + 4 * NZ)
    for name, t in (("trim", trim), ("gains", gains)):
        if t.shape[0] < 2 or not np.all(np.diff(t[:, 0]) > 0):
            raise ControllerDataError(f"table {name!r}: the first column must increase (at least 2 rows)")
    k = 1
    profiles = []
    while f"profile.{k}" in blocks:
        rows = _table(blocks, f"profile.{k}", None, len(PROFILE_COLUMNS))
        if rows.shape[0] > 1 and not np.all(np.diff(rows[:, 0]) > 0):
            raise ControllerDataError(f"table 'profile.{k}': the times must increase")
        cut = rows[:, PROFILE_COLUMNS.index("cut")]
        if not np.all((cut == 0.0) | (cut == 1.0)):
            raise ControllerDataError(f"table 'profile.{k}': cut must be 0 or 1")
        profiles.append(Profile(str(blocks.get(f"profile.{k}.name", "")), rows,
                                _plant_parse(str(blocks.get(f"profile.{k}.plant", "")))))
        k += 1
    extra = sorted(n for n in blocks if n.startswith("profile.") and int(n.split(".")[1]) > k - 1)
    if extra:
        raise ControllerDataError(f"block {extra[0]!r} without the profiles before it")
    return ControllerData(vehicle=dict(zip(names, vehicle[0].tolist())),
                          settings=dict(zip(SETTINGS, settings[0].tolist())),
                          trim=trim, gains=gains, profiles=tuple(profiles),
                          plant_guid=str(blocks.get("plant_guid", "")), description=str(blocks.get("description", "")))


def read_fmu(fmu: str | Path) -> ControllerData:
    """The data file inside a controller FMU."""
    try:
        with zipfile.ZipFile(fmu) as z:
            return read(z.read(RESOURCE))
    except KeyError:
        raise ControllerDataError(f"{fmu}: no {RESOURCE}") from None


def write_fmu(base: str | Path, data: bytes, out: str | Path) -> Path:
    """A copy of the controller FMU ``base`` whose resources/controller.dat is ``data`` (everything else
    byte for byte); written atomically (a failure leaves no file at ``out``)."""
    base, out = Path(base), Path(out)
    read(data)  # never package a file the FMU would refuse on structure
    try:
        src = zipfile.ZipFile(base)
    except (OSError, zipfile.BadZipFile) as e:
        raise ControllerDataError(f"{base}: not a readable FMU ({e})") from None
    with src:
        if "modelDescription.xml" not in src.namelist():
            raise ControllerDataError(f"{base}: no modelDescription.xml: not an FMU")
        if b'modelName="TailSitterController"' not in src.read("modelDescription.xml"):
            raise ControllerDataError(f"{base}: not a TailSitterController FMU")
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                if item.filename != RESOURCE:
                    dst.writestr(item, src.read(item.filename))
            dst.writestr(RESOURCE, data)
    with atomic_open(out, "wb") as f:
        f.write(buf.getvalue())
    return out

