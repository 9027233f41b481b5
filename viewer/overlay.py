"""The browser overlay: plots dock, timeline, HUD, readouts, sky (``viewer/web/*.js``) and its data.

The overlay is plain JavaScript that viser runs in the page (viser's ``RunJavascriptMessage``, the
message its own Plotly support uses; it is also recorded into exported files).  It gets every
column of every run once, as base64 float arrays, and follows playback by reading the pose of a
scene frame, the *clock*, that the server moves to ``(t, trim point, flags)`` with every frame.
What the user does in the overlay (seek on a chart or the timeline, keyboard shortcuts, pick a
trim point) comes back as value updates of a hidden GUI text field, the *bridge*, as
``"<seq>|<command> <args>"`` (see :func:`parse_command`).
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import viser
from viser import _messages

from tailsitter_fmu.flight.phases import PHASE_COLUMN, PHASES, phase_name

from .decimate import uniform_indices
from .loading import Envelope
from .playback import SPEEDS
from .plots import default_charts
from .runs import Run, RunSet
from .scene import SCENE_SCALE
from .signals import GROUPS, OTHER, REFERENCES, catalog

WEB = Path(__file__).resolve().parent / "web"
MODULES = ("core.js", "charts.js", "dock.js", "hud.js", "sky.js", "envelope.js")
CLOCK = "/tsv_clock"
MAX_SAMPLES = 20000  # per run sent to the browser (a longer record is thinned uniformly)
RPM = 60.0 / (2.0 * math.pi)
PHASE_COLORS: dict[int, str] = {0: "#9ecae1", 1: "#fdd0a2", 2: "#b5e3a8", 3: "#fcbba1", 4: "#cbc9e2", 5: "#d0d0d0",
                                6: "#bdbdbd", 7: "#fee391", 8: "#c6dbef", 9: "#fdae6b", 10: "#fa9fb5"}
FLAG_PLAYING, FLAG_LIVE = 1, 2


@lru_cache(maxsize=1)
def library_source() -> str:
    """The overlay's code (defines ``window.__tsv`` once per page and version)."""
    css = (WEB / "overlay.css").read_text(encoding="utf-8")
    js = "\n".join((WEB / m).read_text(encoding="utf-8") for m in MODULES)
    version = hashlib.sha1((css + js).encode("utf-8")).hexdigest()[:12]
    return ("(function () {\n"
            f"if (window.__tsv && window.__tsv.version === {json.dumps(version)}) return;\n"
            f"window.__tsv = {{ version: {json.dumps(version)}, css: {json.dumps(css)} }};\n"
            f"{js}\n}})();\n")


def _b64(a: npt.ArrayLike, dtype: str) -> str:
    """Little-endian bytes of a float array (what JavaScript's typed arrays read), base64."""
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def phase_segments(time: npt.NDArray[np.float64], phase: npt.NDArray[np.float64]) -> list[list[Any]]:
    """[[t_start, t_end, code, name], ...] of the contiguous runs of one phase code.

    A segment ends where the next one starts (the last one at the last sample); a code that is not
    an integer of the phase table is named "unknown".
    """
    if time.size == 0:
        return []
    p = np.asarray(phase, dtype=np.float64)
    change = np.flatnonzero(~((p[1:] == p[:-1]) | (np.isnan(p[1:]) & np.isnan(p[:-1])))) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [time.size - 1]])
    out: list[list[Any]] = []
    for a, b in zip(starts, ends):
        code = float(p[a])
        name = phase_name(code)
        out.append([float(time[a]), float(time[b]), int(code) if name != "unknown" else -1, name])
    return out


def run_payload(run: Run, start: int = 0, stop: int | None = None) -> dict[str, Any]:
    """Times and every column of a run (or rows start:stop of it) for the browser."""
    t = run.traj.time
    stop = t.size if stop is None else stop
    idx = np.arange(start, stop)
    if idx.size > MAX_SAMPLES:
        idx = start + uniform_indices(idx.size, MAX_SAMPLES)
    cols = {k: _b64(v[idx], "<f4") for k, v in run.columns.items() if k != "time"}
    return {"name": run.name, "index": run.index, "color": run.color, "n": int(idx.size), "t": _b64(t[idx], "<f8"),
            "cols": cols, "phases": run_phases(run)}


def run_phases(run: Run) -> list[list[Any]]:
    return phase_segments(run.traj.time, run.columns[PHASE_COLUMN]) if PHASE_COLUMN in run.columns else []


def signals_payload(runs: RunSet) -> dict[str, dict[str, Any]]:
    names: list[str] = []
    for r in runs:
        names += list(r.columns)
    return {s.name: {"unit": s.unit, "k": s.factor, "group": s.group, "desc": s.description, "ref": s.ref_of}
            for s in catalog(names)}


def envelope_payload(env: Envelope | None, params: Mapping[str, float]) -> dict[str, Any] | None:
    if env is None:
        return None
    theta = env["theta_deg"]
    return {
        "name": env.name,
        "theta": theta.tolist(),
        "alpha": (env["alpha_deg"] if env.has("alpha_deg") else theta).tolist(),
        "airspeed": env["airspeed"].tolist(),
        "omega_rpm": (np.abs(env["omega"]) * RPM).tolist(),
        "delta_deg": env["delta_deg"].tolist(),
        "branch": list(env.branch),
        "within": [bool(v) for v in env["within_limits"]] if env.has("within_limits") else None,
        "omega_max_rpm": float(params["omega_max"]) * RPM if "omega_max" in params else None,
        "delta_max_deg": math.degrees(float(params["delta_max"])) if "delta_max" in params else None,
    }


@dataclass
class OverlayConfig:
    bridge: str | None  # uuid of the command field; None in an exported file
    mode: str = "live"  # live | export
    hud_run: int = 0


def payload(runs: RunSet, env: Envelope | None, params: Mapping[str, float], config: OverlayConfig,
            load_id: str) -> dict[str, Any]:
    groups = [g for g, _ in GROUPS] + [REFERENCES, OTHER]
    return {
        "id": load_id,
        "mode": config.mode,
        "bridge": config.bridge,
        "clock": CLOCK,
        "t0": runs.t0,
        "t1": runs.t1,
        "ground_d": runs.ground_d,
        "ground_z_scene": -runs.ground_d * SCENE_SCALE,
        "mass": float(params.get("mass", 0.438)),
        "g": float(params.get("g", 9.81)),
        "speeds": list(SPEEDS),
        "runs": [run_payload(r) for r in runs],
        "signals": signals_payload(runs),
        "groups": groups,
        "charts": default_charts(runs),
        "phase_colors": {str(k): v for k, v in PHASE_COLORS.items()},
        "phase_names": {str(k): v for k, v in PHASES.items()},
        "envelope": envelope_payload(env, params),
        "hud_run": config.hud_run,
    }


def load_source(p: Mapping[str, Any]) -> str:
    return library_source() + f"window.__tsv.load({json.dumps(p, separators=(',', ':'))});\n"


def append_source(load_id: str, run: Run, start: int, stop: int) -> str:
    """JavaScript that appends rows start:stop of a run (live mode)."""
    rp = run_payload(run, start, stop)
    msg = {"id": load_id, "run": run.index, "t": rp["t"], "cols": rp["cols"], "phases": rp["phases"]}
    return f"window.__tsv && window.__tsv.append({json.dumps(msg, separators=(',', ':'))});\n"


def option_source(name: str, value: bool) -> str:
    return f"window.__tsv && window.__tsv.setOption && window.__tsv.setOption({json.dumps(name)}, {json.dumps(value)});\n"


def send_to_client(client: viser.ClientHandle, source: str) -> None:
    """Run JavaScript in one browser tab (not recorded, not replayed to other tabs)."""
    client._websock_connection.queue_message(_messages.RunJavascriptMessage(source=source))  # viser 1.1.1


def send_to_recording(server: viser.ViserServer, source: str) -> None:
    """Run JavaScript through the server's broadcast (recorded by its scene serializer)."""
    server._websock_server.queue_message(_messages.RunJavascriptMessage(source=source))  # viser 1.1.1


# --- the clock and the bridge -------------------------------------------------------------------

def clock_position(t: float, trim: int, playing: bool, live: bool, speed_index: int) -> tuple[float, float, float]:
    flags = (FLAG_PLAYING if playing else 0) | (FLAG_LIVE if live else 0) | (max(0, speed_index) << 2)
    return (float(t), float(trim), float(flags))


@dataclass(frozen=True)
class Command:
    name: str
    args: tuple[str, ...]


COMMANDS = {"seek": 1, "toggle": 0, "play": 0, "pause": 0, "step": 1, "stepsec": 1, "speed": 1, "camera": 1,
            "trim": 1, "live": 0}


def parse_command(text: str) -> Command | None:
    """``"<seq>|<name> <args>"`` -> Command, or None for anything malformed (ignored, never raised)."""
    if "|" not in text:
        return None
    _, body = text.split("|", 1)
    parts = body.split()
    if not parts or parts[0] not in COMMANDS or len(parts) - 1 != COMMANDS[parts[0]]:
        return None
    if parts[0] in ("seek", "stepsec"):
        try:
            if not math.isfinite(float(parts[1])):
                return None
        except ValueError:
            return None
    if parts[0] in ("step", "speed", "trim"):
        try:
            int(parts[1])
        except ValueError:
            return None
    return Command(parts[0], tuple(parts[1:]))
