"""The viewer on a trajectory co-simulated with the project's FMU, in headless chromium.

Separate module: playwright's sync API cannot nest inside the browser module's shared page.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import viser

from test_viewer_browser import CHART, chart_colours, chart_image, pose_is, wait_for, wait_overlay_at
from viewer.app import ViewerApp
from viewer.browser import BrowserMissing, browser_page, canvas_has_pixels, chromium_path, colour_pixels, wait_live
from viewer.cli import load_geometry
from viewer.export import free_port
from viewer.loading import load_trajectory


def test_real_fmu_trajectory(fmu_path: Path, tmp_path: Path, artifacts_dir: Path) -> None:
    """A trajectory co-simulated with the project's FMU loads and renders (hover, then a nose-down elevon step)."""
    try:
        chromium_path()
    except BrowserMissing as e:
        pytest.fail(str(e))
    from tailsitter_fmu.parameters import default_parameters, hover_omega
    from tailsitter_fmu.simulation import simulate, write_result

    w = hover_omega(default_parameters())

    def inputs(t: float, _: dict) -> dict[str, float]:
        d = 0.01 if t > 0.5 else 0.0
        return {"omega1": -1.02 * w, "omega2": 1.02 * w, "delta1": d, "delta2": d}

    csv = tmp_path / "real.csv"
    write_result(simulate(fmu_path, 3.0, 0.01, inputs=inputs), csv)
    traj = load_trajectory(csv)
    assert traj.has("omega1", "delta1", "airspeed")
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    app = ViewerApp(server, traj, load_geometry(None))
    try:
        with browser_page(1280, 800) as page:
            page.goto(f"http://127.0.0.1:{port}")
            wait_live(server, page, timeout=40.0)
            s = app.session()
            page.wait_for_selector(f"{CHART} canvas", timeout=20000)
            thumb = page.locator(f'[id="{s.panels.time_slider._impl.uuid}"]').get_by_role("slider")
            thumb.focus()
            thumb.press("End")
            wait_for(lambda: pose_is(s, traj.t1), what="the last sample of the FMU trajectory")
            wait_overlay_at(page, traj.t1)
            assert canvas_has_pixels(page)
            # a plain FMPy result (no phase, no setpoints): every chart draws (here delta1 = delta2 and
            # omega curves may coincide: the one drawn last covers the other, so one colour per chart)
            for i, colours in enumerate(chart_colours(page)):
                img = chart_image(page, i)
                assert max(colour_pixels(img, c, 45) for c in colours) > 30, f"chart {i} is blank"
            page.screenshot(path=str(artifacts_dir / "viewer_real_fmu.png"))
    finally:
        app.close()
        server.stop()
