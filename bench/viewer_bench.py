"""Viewer bench: startup to first frame, playback frame rate, and what each element of the view costs.

Headless Debian chromium, SwiftShader (software WebGL), 1280x800.  A 60 s flight sampled at 100 Hz
(synthetic hover -> cruise with phases and setpoints) is served in-process and played at x1; the
frame rate is three.js's own frame counter read through playwright (viser renders on demand: the
requestAnimationFrame rate of an idle page is 60 Hz without drawing anything, so it is reported as
``raf`` only), the server's pose update rate from the tab's session.  Target: 30 fps at x1 with
the view a user gets (the defaults: everything but the ground track and the force arrow).

Cost of each element: the same playback with everything shown and with that one element off,
measured interleaved (A B A C A D ...), ``repeats`` times each; reported as the frame rate without
it and as the browser's CPU time per frame that the element adds (all of chromium's processes,
from /proc: on this shared machine the frame rate moves with the other work, the CPU time per frame
much less).  The second vehicle is measured the same way with a second run loaded.  These
comparisons play a fixed 2 s window of cruise in a loop (``WINDOW``): what is in view must be the
same in the configurations compared.

Reference (what the headless setup itself allows): a bare viser scene with one box moved at 30 Hz,
with viser's default camera and with the viewer's near plane (see viewer/scene.py).  Prints a
summary and writes bench/results/viewer.json.

    python bench/viewer_bench.py [--quick]
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import viser  # noqa: E402

from tailsitter_fmu.files import atomic_open  # noqa: E402
from viewer.app import ViewerApp  # noqa: E402
from viewer.browser import browser_page, count_renders, wait_live  # noqa: E402
from viewer.cli import load_geometry  # noqa: E402
from viewer.export import free_port  # noqa: E402
from viewer.loading import load_trajectory  # noqa: E402
from viewer.scene import CAMERA_NEAR  # noqa: E402
from viewer.session import Session  # noqa: E402
from viewer.synthetic import hover_to_cruise, write_csv  # noqa: E402

FIRST_FRAME_JS = "() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(performance.now()))))"
TARGET_FPS = 30.0
WINDOW = (20.0, 22.0)  # s of the 60 s flight (cruise) looped while element costs are measured
ARROWS = ("air", "wind", "velocity", "thrust", "force")


def blank_scene_fps(near: float | None, seconds: float = 4.0) -> dict:
    """Frame rate of a bare viser scene (environment map off, one box moved at 30 Hz), 1280x800."""
    import math
    import threading

    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    stop = threading.Event()
    try:
        server.scene.configure_environment_map(None)
        server.scene.configure_default_lights(True, cast_shadow=False)
        box = server.scene.add_box("/box", color=(200, 60, 60), dimensions=(1.0, 1.0, 1.0), cast_shadow=False,
                                   receive_shadow=False)
        if near is not None:
            server.initial_camera.near = near
        server.initial_camera.position = (5.0, 5.0, 5.0)
        server.initial_camera.look_at = (0.0, 0.0, 0.0)

        def move() -> None:
            t0 = time.perf_counter()
            while not stop.wait(1.0 / 30.0):
                t = time.perf_counter() - t0
                box.position = (math.sin(t), math.cos(t), 0.5)

        threading.Thread(target=move, daemon=True).start()
        with browser_page(1280, 800) as page:
            page.goto(f"http://127.0.0.1:{port}")
            wait_live(server, page, timeout=60.0)
            time.sleep(1.0)
            r = count_renders(page, seconds)
    finally:
        stop.set()
        server.stop()
    return {"renders_per_s": round(r["renders"], 1), "raf_per_s": round(r["raf"], 1), "draw_calls": r["draw_calls"]}


# --- toggles: (label, switch off, switch back on) -------------------------------------------------

def _overlay(name: str) -> tuple[Callable[[Session], None], Callable[[Session], None]]:
    return (lambda s: s.set_overlay_option(name, False)), (lambda s: s.set_overlay_option(name, True))


def _view(*names: str) -> tuple[Callable[[Session], None], Callable[[Session], None]]:
    def off(s: Session) -> None:
        for n in names:
            s.set_option(n, False)

    def on(s: Session) -> None:
        for n in names:
            s.set_option(n, True)

    return off, on


ELEMENTS: dict[str, tuple[Callable[[Session], None], Callable[[Session], None]]] = {
    "sky and ground": _overlay("sky"),
    "HUD and readouts": _overlay("hud"),
    "plots dock": _overlay("plots"),
    "arrows (air, wind, velocity, thrust)": _view(*ARROWS[:4]),
    "height line and shadow": _view("heights"),
    "ground track": _view("track"),
    "flight path": _view("path"),
    "ground grid": _view("grid"),
}


def chromium_cpu_seconds(page: Any) -> float:
    """CPU time (user + system) of every process of this page's browser so far (Linux /proc).

    Frame rates on this shared 2-core machine move with the other work on it; the CPU time the
    browser spends per frame (renderer, GPU process with SwiftShader, browser process) much less:
    it is what an element costs."""
    profile = getattr(page, "tsv_profile", None)
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes()
            if profile is None or profile.encode() not in cmd:
                continue
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        except (OSError, IndexError, ValueError):
            continue
    return total


def measure(page: Any, seconds: float) -> tuple[float, float]:
    """(frames per second, CPU ms of the browser per frame) over ``seconds`` of playback."""
    time.sleep(0.5)
    c0 = chromium_cpu_seconds(page)
    r = count_renders(page, seconds)
    c1 = chromium_cpu_seconds(page)
    fps = float(r["renders"])
    return fps, 1000.0 * (c1 - c0) / max(1.0, fps * seconds)


def element_costs(page: Any, s: Session, repeats: int, seconds: float) -> dict[str, Any]:
    """fps and browser CPU per frame with everything on, and with each element off, interleaved."""
    full: list[tuple[float, float]] = []
    without: dict[str, list[tuple[float, float]]] = {k: [] for k in ELEMENTS}
    for _ in range(repeats):
        for name, (off, on) in ELEMENTS.items():
            full.append(measure(page, seconds))
            off(s)
            without[name].append(measure(page, seconds))
            on(s)
    f = statistics.median(x[0] for x in full)
    cf = statistics.median(x[1] for x in full)
    out: dict[str, Any] = {"everything": {"fps": round(f, 1), "fps_spread": [round(min(x[0] for x in full), 1),
                                                                             round(max(x[0] for x in full), 1)],
                                          "cpu_ms_per_frame": round(cf, 2)}}
    for name, v in without.items():
        w = statistics.median(x[0] for x in v)
        cw = statistics.median(x[1] for x in v)
        out[name] = {"fps_without": round(w, 1), "cpu_ms_per_frame": round(cf - cw, 2)}
    return out


def main() -> int:
    quick = "--quick" in sys.argv
    repeats, seconds = (1, 2.0) if quick else (2, 2.5)  # python -m bench gives it 300 s (180 s with --quick)
    with tempfile.TemporaryDirectory() as d:
        csv = Path(d) / "flight60.csv"
        write_csv(str(csv), hover_to_cruise(duration=60.0, rate=100.0))
        csv2 = Path(d) / "flight60b.csv"
        write_csv(str(csv2), hover_to_cruise(duration=60.0, rate=100.0, cruise_speed=15.0, lag=0.8))
        t0 = time.perf_counter()
        traj = load_trajectory(csv)
        t_load = time.perf_counter() - t0
        port = free_port()
        server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
        app = ViewerApp(server, traj, load_geometry(None))
        t_server = time.perf_counter() - t0
        try:
            with browser_page(1280, 800) as page:
                t_browser = time.perf_counter() - t0
                g0 = time.perf_counter()
                page.goto(f"http://127.0.0.1:{port}")
                wait_live(server, page, timeout=60.0)
                page.wait_for_selector(".tsv-chart-flight canvas", timeout=60000)
                page.evaluate(FIRST_FRAME_JS)
                t_first = time.perf_counter() - g0
                s = app.session()
                time.sleep(1.0)
                idle = count_renders(page, 3.0)
                page.get_by_role("button", name="Play").click()
                while not s.playback.playing:
                    time.sleep(0.01)
                time.sleep(0.5)
                n0, f0, w0, tt0 = s.pose_updates, s.playback.frames, time.perf_counter(), s.playback.time
                c0 = chromium_cpu_seconds(page)
                play = count_renders(page, 5.0)
                c1 = chromium_cpu_seconds(page)
                n1, f1, w1, tt1 = s.pose_updates, s.playback.frames, time.perf_counter(), s.playback.time
                cpu_play = 1000.0 * (c1 - c0) / max(1.0, play["renders"] * 5.0)
                fps_play = play["renders"]
                speed = (tt1 - tt0) / (w1 - w0)
                # element costs on a fixed 2 s window of cruise played in a loop: the picture (what is in
                # view) must not change between the configurations being compared
                s.playback.set_range(WINDOW[0], WINDOW[1])
                s.seek(WINDOW[0])
                if not s.playback.playing:
                    s.toggle_play()
                s.set_option("track", True)  # off by default; every element is shown for the comparisons
                costs = element_costs(page, s, repeats, seconds)
                # the second vehicle (and its path, track, height line, plots): one run vs two
                one, two = [], []
                from viewer.runs import RunSet

                runs1 = app.runs
                runs2 = RunSet([traj, load_trajectory(csv2)])
                for _ in range(repeats):
                    one.append(measure(page, seconds))
                    app.set_runs(runs2)
                    s.playback.set_range(WINDOW[0], WINDOW[1])
                    s.seek(WINDOW[0])
                    s.toggle_play()
                    two.append(measure(page, seconds))
                    app.set_runs(runs1)
                    s.playback.set_range(WINDOW[0], WINDOW[1])
                    s.seek(WINDOW[0])
                    s.toggle_play()
                costs["second run (ghost vehicle, path, track, plots)"] = {
                    "fps_one_run": round(statistics.median(x[0] for x in one), 1),
                    "fps_two_runs": round(statistics.median(x[0] for x in two), 1),
                    "cpu_ms_per_frame": round(statistics.median(x[1] for x in two) - statistics.median(x[1] for x in one), 2)}
                if s.playback.playing:
                    s.toggle_play()
            # the same playback in a small window: how much is software fill rate
            with browser_page(640, 400) as small:
                small.goto(f"http://127.0.0.1:{port}")
                wait_live(server, small, timeout=60.0)
                s2 = app.session(index=1) if len(app.all_sessions()) > 1 else app.session()
                time.sleep(1.0)
                s2.toggle_play()
                time.sleep(0.5)
                fps_small = count_renders(small, 4.0)["renders"]
                s2.toggle_play()
        finally:
            app.close()
            server.stop()
    blank_default = blank_scene_fps(None)
    blank_near = blank_scene_fps(CAMERA_NEAR)
    res = {
        "flight": {"duration_s": traj.duration, "samples": traj.n, "rate_hz": 100.0},
        "load_csv_s": round(t_load, 3),
        "server_ready_s": round(t_server, 3),
        "browser_launch_s": round(t_browser - t_server, 3),
        "page_to_first_frame_s": round(t_first, 3),
        "start_to_first_frame_s": round(t_server + (t_browser - t_server) + t_first, 3),
        "fps_idle": round(idle["renders"], 1),
        "raf_idle": round(idle["raf"], 1),
        "fps_playback_x1": round(fps_play, 1),
        "raf_playback_x1": round(play["raf"], 1),
        "draw_calls_per_frame": play["draw_calls"],
        "triangles_per_frame": play["triangles"],
        "fps_playback_x1_640x400": round(fps_small, 1),
        "server_pose_updates_per_s": round((n1 - n0) / (w1 - w0), 1),
        "server_playback_frames_per_s": round((f1 - f0) / (w1 - w0), 1),
        "playback_speed_measured": round(speed, 3),
        "browser_cpu_ms_per_frame_x1": round(cpu_play, 2),
        "element_costs": costs,
        "target_fps": TARGET_FPS,
        "meets_target": bool(fps_play >= TARGET_FPS and (n1 - n0) / (w1 - w0) >= 0.9 * TARGET_FPS),
        "reference_blank_scene_default_camera": blank_default,
        "reference_blank_scene_near_plane_1.05": blank_near,
        "renderer": f"headless Debian chromium 1280x800, SwiftShader (software WebGL), {os.cpu_count()} CPU cores",
        "load_average": [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
        "viser": viser.__version__,
    }
    for k, v in res.items():
        if k == "element_costs":
            print("element costs (everything shown vs that element off, interleaved):")
            for name, c in v.items():
                print(f"    {name:42s} {c}")
        else:
            print(f"{k:32s} {v}")
    out = ROOT / "bench" / "results" / "viewer.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(out, "w", encoding="utf-8") as f:
        json.dump(res, f, indent=2)
        f.write("\n")
    print(f"wrote {out.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
