"""Viewer bench: startup to first rendered frame and playback frame rate in headless chromium.

A 60 s flight sampled at 100 Hz (synthetic hover -> cruise) is served in-process; the page's frame
rate is three.js's own frame counter read through playwright (viser renders on demand: the
requestAnimationFrame rate of an idle page is 60 Hz without drawing anything, so it is reported as
``raf`` only), the server's pose update rate from the app's counter.  Target: 30 fps at x1.

Reference (what the headless setup itself allows): a bare viser scene with one box moved at 30 Hz,
with viser's default camera (near plane 0.01) and with the viewer's (near plane beyond viser's
full-screen background-image pass, see viewer/scene.py).  Prints a summary and writes
bench/results/viewer.json.

    python bench/viewer_bench.py
"""

from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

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
from viewer.synthetic import hover_to_cruise, write_csv  # noqa: E402

FIRST_FRAME_JS = "() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(performance.now()))))"
TARGET_FPS = 30.0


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


def main() -> int:
    with tempfile.TemporaryDirectory() as d:
        csv = Path(d) / "flight60.csv"
        write_csv(str(csv), hover_to_cruise(duration=60.0, rate=100.0))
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
                page.evaluate(FIRST_FRAME_JS)
                t_first = time.perf_counter() - g0
                time.sleep(1.0)
                idle = count_renders(page, 3.0)
                page.get_by_role("button", name="Play").click()
                while not app.playback.playing:
                    time.sleep(0.01)
                time.sleep(0.5)
                n0, f0, w0, tt0 = app.pose_updates, app.playback.frames, time.perf_counter(), app.playback.time
                play = count_renders(page, 5.0)
                fps_play = play["renders"]
                n1, f1, w1, tt1 = app.pose_updates, app.playback.frames, time.perf_counter(), app.playback.time
                speed = (tt1 - tt0) / (w1 - w0)
                page.get_by_role("button", name="Pause").click()
            # the same playback in a small window: how much is software fill rate
            with browser_page(640, 400) as small:
                small.goto(f"http://127.0.0.1:{port}")
                wait_live(server, small, timeout=60.0)
                time.sleep(1.0)
                app.toggle_play()
                time.sleep(0.5)
                fps_small = count_renders(small, 4.0)["renders"]
                app.toggle_play()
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
        "target_fps": TARGET_FPS,
        "meets_target": bool(fps_play >= TARGET_FPS and (n1 - n0) / (w1 - w0) >= TARGET_FPS),
        "reference_blank_scene_default_camera": blank_default,
        "reference_blank_scene_near_plane_1.05": blank_near,
        "renderer": f"headless Debian chromium 1280x800, SwiftShader (software WebGL), {os.cpu_count()} CPU cores",
        "python": platform.python_version(),
        "viser": viser.__version__,
    }
    for k, v in res.items():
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
