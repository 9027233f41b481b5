"""ArduPilot waypoint files (``QGC WPL 110``, what Mission Planner, QGroundControl and MAVProxy's
``wp save`` write): read, check, and turn into the items the mission protocol uploads.

Each line after the header: ``seq current frame command p1 p2 p3 p4 x y z autocontinue`` (tab or space
separated), x and y the latitude and longitude in degrees, z the altitude in m in the item's frame.
Item 0 is the home position (ArduPilot replaces it with its own home).
"""

from __future__ import annotations

import math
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
    lines = [ln.strip() for ln in text.splitlines()]
    if not lines or not lines[0].startswith(HEADER):
        raise MissionError(f"{source}: not an ArduPilot waypoint file (the first line must be {HEADER!r})")
    items: list[Item] = []
    for n, ln in enumerate(lines[1:], start=2):
        if not ln or ln.startswith("#"):
            continue
        f = ln.split()
        if len(f) != 12:
            raise MissionError(f"{source}:{n}: {len(f)} fields, a waypoint line has 12 (seq current frame command "
                               "p1 p2 p3 p4 lat lon alt autocontinue)")
        try:
            seq, _cur, frame, cmd = (int(x) for x in f[:4])
            vals = [float(x) for x in f[4:11]]
            auto = int(f[11])
        except ValueError:
            raise MissionError(f"{source}:{n}: a field is not a number: {ln!r}") from None
        if not all(math.isfinite(v) for v in vals):
            raise MissionError(f"{source}:{n}: a field is not finite: {ln!r}")
        big = [k for k, v in enumerate(vals[:4] + vals[6:]) if abs(v) > FLOAT32_MAX]
        if big:
            k = (0, 1, 2, 3, 6)[big[0]]
            raise MissionError(f"{source}:{n}: {PARAM_NAMES[k]} = {vals[k]:g} does not fit a MAVLink float "
                               f"(at most {FLOAT32_MAX:.4g})")
        if not abs(vals[6]) < ALT_MAX_M:
            raise MissionError(f"{source}:{n}: altitude {vals[6]:g} m is beyond the +-{ALT_MAX_M:g} m ArduPilot "
                               "can hold")
        if seq != len(items):
            raise MissionError(f"{source}:{n}: item number {seq}, expected {len(items)}")
        if cmd not in mavlink.enums["MAV_CMD"]:
            raise MissionError(f"{source}:{n}: unknown MAVLink command {cmd}")
        if frame not in mavlink.enums["MAV_FRAME"]:
            raise MissionError(f"{source}:{n}: unknown MAVLink frame {frame}")
        if frame in GLOBAL_FRAMES and (abs(vals[4]) > 90 or abs(vals[5]) > 180):
            raise MissionError(f"{source}:{n}: latitude {vals[4]:g}, longitude {vals[5]:g} are not a position")
        items.append(Item(seq, frame, cmd, *vals, auto))
    if len(items) < 2:
        raise MissionError(f"{source}: no mission items after the home position")
    return items


def load(path: str | Path | None = None) -> list[Item]:
    """A waypoint file's items, or the shipped MAVion circuit (``None``)."""
    if path is None:
        text = resources.files(__package__).joinpath("data", "circuit.waypoints").read_text(encoding="utf-8")
        return parse(text, "<built-in circuit>")
    p = Path(path)
    return parse(read_text(p, "mission file", MissionError), str(p))
