"""Viewer bench: startup to first rendered frame and playback frame rate in headless chromium.

A 60 s flight sampled at 100 Hz (synthetic hover -> cruise) is served in-process; the page's frame
rate is counted with requestAnimationFrame through playwright, the server's pose update rate from
the app's counter.  Target: 30 fps at x1.  Prints a summary and writes bench/results/viewer.json.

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
from viewer.browser import browser_page, count_frames, wait_live  # noqa: E402
from viewer.cli import load_geometry  # noqa: E402
from viewer.export import free_port  # noqa: E402
from viewer.loading import load_trajectory  # noqa: E402
from viewer.synthetic import hover_to_cruise, write_csv  # noqa: E402

FIRST_FRAME_JS = "() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(performance.now()))))"
TARGET_FPS = 30.0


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
                fps_idle = count_frames(page, 3.0)
                page.get_by_role("button", name="Play").click()
                while not app.playback.playing:
                    time.sleep(0.01)
                time.sleep(0.5)
                n0, f0, w0, tt0 = app.pose_updates, app.playback.frames, time.perf_counter(), app.playback.time
                fps_play = count_frames(page, 5.0)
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
                fps_small = count_frames(small, 4.0)
                app.toggle_play()
        finally:
            app.close()
            server.stop()
    res = {
        "flight": {"duration_s": traj.duration, "samples": traj.n, "rate_hz": 100.0},
        "load_csv_s": round(t_load, 3),
        "server_ready_s": round(t_server, 3),
        "browser_launch_s": round(t_browser - t_server, 3),
        "page_to_first_frame_s": round(t_first, 3),
        "start_to_first_frame_s": round(t_server + (t_browser - t_server) + t_first, 3),
        "fps_idle": round(fps_idle, 1),
        "fps_playback_x1": round(fps_play, 1),
        "fps_playback_x1_640x400": round(fps_small, 1),
        "server_pose_updates_per_s": round((n1 - n0) / (w1 - w0), 1),
        "server_playback_frames_per_s": round((f1 - f0) / (w1 - w0), 1),
        "playback_speed_measured": round(speed, 3),
        "target_fps": TARGET_FPS,
        "meets_target": bool(fps_play >= TARGET_FPS and (n1 - n0) / (w1 - w0) >= TARGET_FPS),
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
