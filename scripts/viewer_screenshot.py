"""The README's picture: a real screenshot of the viewer on the built-in ``transition`` flight.

    .venv/bin/python scripts/viewer_screenshot.py [--fmu dist/TailSitter.fmu] [--t 6.0] [--out docs/viewer-transition.png]

Flies ``transition`` through the FMU, computes the trim envelope, serves the viewer on both, opens it in
headless Debian chromium (viewer/browser.py), seeks to ``--t``, and writes the screenshot (1280 x 800),
colour-quantised to keep the committed file small.  Not a test: tests/test_docs.py checks the committed
picture is there, is this size and shows the viewer's colours.
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main() -> int:
    import viser
    from PIL import Image

    from tailsitter_fmu.files import atomic_write
    from tailsitter_fmu.flight import scenarios
    from viewer.app import ViewerApp
    from viewer.browser import browser_page, wait_live
    from viewer.cli import load_params
    from viewer.export import free_port
    from viewer.loading import parse_envelope, trajectory_from_array
    from viewer.vehicle import VehicleGeometry

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu", help="the FMU to fly (default: the library's)")
    ap.add_argument("--t", type=float, default=6.0, help="time of the picture in the flight (s)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "viewer-transition.png"))
    a = ap.parse_args()
    res = scenarios.run(scenarios.load("transition"), fmu=a.fmu)
    params = load_params(None)
    with tempfile.TemporaryDirectory() as d:
        env_csv = Path(d) / "envelope.csv"
        import subprocess

        subprocess.run([sys.executable, "-m", "tailsitter_fmu", "trim", "--out", str(env_csv)], check=True,
                       cwd=ROOT, capture_output=True)
        env = parse_envelope(env_csv.read_bytes(), "envelope.csv")
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    app = ViewerApp(server, trajectory_from_array(res.result, "transition.csv"), VehicleGeometry.from_parameters(params),
                    env, source=Path("transition.csv"), params=params)
    try:
        with browser_page(1280, 800) as page:
            page.goto(f"http://127.0.0.1:{port}")
            wait_live(server, page, timeout=40.0)
            s = app.session()
            page.wait_for_selector(".tsv-chart-flight canvas", timeout=20000)
            if s.playback.playing:
                s.toggle_play()
            s.seek(a.t)
            time.sleep(3.0)
            for b in page.locator(".mantine-Notification-root button").all():  # "software WebGL" notice
                b.click()
            time.sleep(1.5)
            png = page.screenshot()
    finally:
        app.close()
        server.stop()
    img = Image.open(io.BytesIO(png)).convert("RGB").quantize(colors=192, method=Image.Quantize.MEDIANCUT)

    def save(tmp: Path) -> None:
        img.save(tmp, format="PNG", optimize=True)

    atomic_write(a.out, save)
    print(f"wrote {a.out} ({Path(a.out).stat().st_size // 1024} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
