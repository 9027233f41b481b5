"""Mission files: read, check, and turn into the items the mission protocol uploads.

- waypoint files (``QGC WPL 110``, what Mission Planner, QGroundControl and MAVProxy's ``wp save``
  write): each line after the header ``seq current frame command p1 p2 p3 p4 x y z autocontinue`` (tab
  or space separated), x and y the latitude and longitude in degrees, z the altitude in m in the item's
  frame; item 0 is the home position (ArduPilot replaces it with its own home; PX4 is sent the others);
- QGroundControl plans (``.plan``, JSON: ``{"fileType": "Plan", "mission": {"items": [...],
  "plannedHomePosition": [lat, lon, alt]}}``): each ``SimpleItem``'s ``command``, ``frame`` and seven
  ``params`` (p1-p4, latitude, longitude, altitude; ``null`` is NaN); the planned home becomes item 0.
  Complex items (surveys, landing patterns) are refused: save the plan with them expanded.

:func:`check_px4` refuses, before PX4 starts, what PX4 would: a command it does not fly, a frame it
does not take, a mission without a landing (its VTOL default MIS_TKO_LAND_REQ 2).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from pymavlink import mavutil

from ..files import read_text

mavlink = mavutil.mavlink
HEADER = "QGC WPL 110"
GLOBAL_FRAMES = {mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_INT,
                 mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                 mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}


FLOAT32_MAX = 3.4028234663852886e38   # MISSION_ITEM_INT's params and z are float32 on the wire
ALT_MAX_M = 83000.0   # ArduPilot's Location keeps the altitude in int32 cm: it refuses |alt| beyond this
PARAM_NAMES = ("p1", "p2", "p3", "p4", "lat", "lon", "alt")


class MissionError(ValueError):
    """A waypoint file that cannot be flown; the message names the file and line."""


@dataclass(frozen=True)
class Item:
    seq: int
    frame: int
    command: int
    param1: float
    param2: float
    param3: float
    param4: float
    lat: float        # deg
    lon: float        # deg
    alt: float        # m
    autocontinue: int

    @property
    def name(self) -> str:
        e = mavlink.enums["MAV_CMD"].get(self.command)
        return e.name if e is not None else str(self.command)

    @property
    def x(self) -> int:   # MISSION_ITEM_INT's x: degE7 for a global frame
        return round(self.lat * 1e7) if self.frame in GLOBAL_FRAMES else round(self.lat)

    @property
    def y(self) -> int:
        return round(self.lon * 1e7) if self.frame in GLOBAL_FRAMES else round(self.lon)

    @property
    def z(self) -> float:
        return self.alt


def parse(text: str, source: str = "<mission>") -> list[Item]:
    return _parse_lines([ln.strip() for ln in text.splitlines()], source)


def _parse_lines(lines: list[str], source: str, nan_params: bool = False,
                 where: Callable[[int], str] | None = None) -> list[Item]:
    """``nan_params``: p1-p4 may be NaN (a plan's null: the autopilot's default); ``where(line)``: how a
    message names a line (default ``source:line``)."""
    at = where or (lambda n: f"{source}:{n}")
    if not lines or not lines[0].startswith(HEADER):
        raise MissionError(f"{source}: not a waypoint file (QGC WPL 110: the first line must be {HEADER!r}) "
                           "nor a QGroundControl plan (.plan JSON)")
    items: list[Item] = []
    for n, ln in enumerate(lines[1:], start=2):
        if not ln or ln.startswith("#"):
            continue
        f = ln.split()
        if len(f) != 12:
            raise MissionError(f"{at(n)}: {len(f)} fields, a waypoint line has 12 (seq current frame command "
                               "p1 p2 p3 p4 lat lon alt autocontinue)")
        try:
            seq, _cur, frame, cmd = (int(x) for x in f[:4])
            vals = [float(x) for x in f[4:11]]
            auto = int(f[11])
        except ValueError:
            raise MissionError(f"{at(n)}: a field is not a number: {ln!r}") from None
        if not all(math.isfinite(v) or (nan_params and k < 4 and math.isnan(v)) for k, v in enumerate(vals)):
            raise MissionError(f"{at(n)}: a field is not finite: {ln!r}")
        big = [k for k, v in enumerate(vals[:4] + vals[6:]) if math.isfinite(v) and abs(v) > FLOAT32_MAX]
        if big:
            k = (0, 1, 2, 3, 6)[big[0]]
            raise MissionError(f"{at(n)}: {PARAM_NAMES[k]} = {vals[k]:g} does not fit a MAVLink float "
                               f"(at most {FLOAT32_MAX:.4g})")
        if not abs(vals[6]) < ALT_MAX_M:
            raise MissionError(f"{at(n)}: altitude {vals[6]:g} m is beyond the +-{ALT_MAX_M:g} m ArduPilot "
                               "can hold")
        if seq != len(items):
            raise MissionError(f"{at(n)}: item number {seq}, expected {len(items)}")
        if cmd not in mavlink.enums["MAV_CMD"]:
            raise MissionError(f"{at(n)}: unknown MAVLink command {cmd}")
        if frame not in mavlink.enums["MAV_FRAME"]:
            raise MissionError(f"{at(n)}: unknown MAVLink frame {frame}")
        if frame in GLOBAL_FRAMES and (abs(vals[4]) > 90 or abs(vals[5]) > 180):
            raise MissionError(f"{at(n)}: latitude {vals[4]:g}, longitude {vals[5]:g} are not a position")
        items.append(Item(seq, frame, cmd, *vals, auto))
    if len(items) < 2:
        raise MissionError(f"{source}: no mission items after the home position")
    return items


PLAN_FILE_TYPE = "Plan"


def _plan_number(source: str, where: str, v: object, nan_ok: bool = True) -> float:
    if v is None and nan_ok:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise MissionError(f"{source}: {where} = {v!r} is not a finite number")
    return float(v)


def parse_plan(text: str, source: str = "<plan>") -> list[Item]:
    """A QGroundControl .plan's mission as items, the planned home first (MissionError naming the item)."""
    import json

    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise MissionError(f"{source}: not a QGroundControl plan (JSON: {e.msg} at line {e.lineno} column {e.colno})") \
            from None
    if not isinstance(data, dict) or data.get("fileType") != PLAN_FILE_TYPE:
        raise MissionError(f"{source}: not a QGroundControl plan (no \"fileType\": \"Plan\")")
    m = data.get("mission")
    if not isinstance(m, dict) or not isinstance(m.get("items"), list):
        raise MissionError(f"{source}: the plan has no \"mission\" with \"items\"")
    home = m.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3):
        raise MissionError(f"{source}: mission.plannedHomePosition must be [latitude, longitude, altitude]")
    hl, ho, ha = (_plan_number(source, "mission.plannedHomePosition", v, nan_ok=False) for v in home)
    lines = [HEADER, f"0 1 0 16 0 0 0 0 {hl!r} {ho!r} {ha!r} 1"]
    for k, it in enumerate(m["items"]):
        where = f"mission item {k + 1}"
        if not isinstance(it, dict):
            raise MissionError(f"{source}: {where} is not an object")
        if it.get("type") != "SimpleItem":
            raise MissionError(f"{source}: {where} is a {it.get('type')!r} item (only SimpleItem: save the plan with "
                               "its complex items expanded)")
        for key in ("command", "frame", "params"):
            if key not in it:
                raise MissionError(f"{source}: {where} has no {key!r}")
        cmd, frame, params = it["command"], it["frame"], it["params"]
        if isinstance(cmd, bool) or not isinstance(cmd, int) or isinstance(frame, bool) or not isinstance(frame, int):
            raise MissionError(f"{source}: {where}: command {cmd!r} and frame {frame!r} must be integers")
        if not (isinstance(params, list) and len(params) == 7):
            raise MissionError(f"{source}: {where}: params must be seven numbers (p1-p4, latitude, longitude, altitude)")
        vals = [_plan_number(source, f"{where} params[{i}]", v) for i, v in enumerate(params)]
        for i in (4, 5, 6):
            if math.isnan(vals[i]):
                vals[i] = 0.0
        auto = 1 if it.get("autoContinue", True) else 0
        lines.append(f"{k + 1} 0 {frame} {cmd} " + " ".join(repr(v) for v in vals) + f" {auto}")
    return _parse_lines(lines, source, nan_params=True,
                        where=lambda n: f"{source}: " + ("mission.plannedHomePosition" if n == 2 else f"mission item {n - 2}"))


def load(path: str | Path | None = None, builtin: str = "circuit.waypoints") -> list[Item]:
    """A waypoint file's or a QGroundControl plan's items (by the content), or a shipped mission
    (``None``: ``builtin``, from data/)."""
    if path is None:
        text = resources.files(__package__).joinpath("data", builtin).read_text(encoding="utf-8")
        source = f"<built-in {builtin}>"
    else:
        text = read_text(Path(path), "mission file", MissionError)
        source = str(path)
    if text.lstrip().startswith("{"):
        return parse_plan(text, source)
    return parse(text, source)


# --- what PX4 flies (navigator/mavlink_mission.cpp at v1.16: parse_mavlink_mission_item) -----------------
PX4_POSITION_COMMANDS = {16, 17, 18, 19, 21, 22, 31, 84, 85, 201, 5000, 5001, 5002, 5003, 5004, 5100, 195}
PX4_POSITION_FRAMES = {mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_INT,
                       mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
PX4_LANDINGS = {mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_NAV_VTOL_LAND}


def check_px4(items: list[Item], source: str = "<mission>") -> list[Item]:
    """The items PX4 is sent (all but item 0, the home, numbered from 0), or MissionError naming the first
    one PX4 would refuse: a command without a position in a frame other than MAV_FRAME_MISSION (2), a
    command with a position in a frame other than global (0, 3, 5, 6), no landing item (MIS_TKO_LAND_REQ)."""
    out = []
    for it in items[1:]:
        if it.command in PX4_POSITION_COMMANDS:
            if it.frame not in PX4_POSITION_FRAMES:
                raise MissionError(f"{source}: item {it.seq} ({it.name}) is in frame {it.frame}: PX4 takes its "
                                   "position in frame 0 (global), 3 (relative altitude) or their _INT forms")
        elif it.frame != mavlink.MAV_FRAME_MISSION:
            raise MissionError(f"{source}: item {it.seq} ({it.name}) is in frame {it.frame}: PX4 takes a command "
                               f"without a position in frame {mavlink.MAV_FRAME_MISSION} (MAV_FRAME_MISSION)")
        out.append(Item(len(out), it.frame, it.command, it.param1, it.param2, it.param3, it.param4, it.lat, it.lon,
                        it.alt, it.autocontinue))
    if not any(it.command in PX4_LANDINGS for it in out):
        raise MissionError(f"{source}: no landing item (NAV_VTOL_LAND 85 or NAV_LAND 21): PX4's VTOL missions need one "
                           "(MIS_TKO_LAND_REQ 2)")
    return out
