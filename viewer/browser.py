"""Headless Debian chromium through playwright, for the viewer's browser tests and bench.

Not used by the viewer itself.  ``playwright install`` is not used: the system chromium is driven.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
CANVAS = 'canvas[data-engine^="three.js"]'


class BrowserMissing(RuntimeError):
    pass


def chromium_path() -> str:
    p = shutil.which("chromium") or (CHROMIUM if Path(CHROMIUM).exists() else None)
    if p is None:
        raise BrowserMissing("Debian chromium is not installed (/usr/bin/chromium): "
                             "run `apt-get update && apt-get install -y chromium`")
    return p


@contextmanager
def browser_page(width: int = 1280, height: int = 800) -> Iterator[Any]:
    """A fresh headless chromium page (persistent context in a temporary profile)."""
    from playwright.sync_api import sync_playwright

    exe = chromium_path()
    profile = tempfile.mkdtemp(prefix="viewer-chromium-")
    try:
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(profile, executable_path=exe, headless=True, args=FLAGS,
                                                        viewport={"width": width, "height": height})
            try:
                page = ctx.pages[0] if ctx.pages else ctx.new_page()
                page.tsv_profile = profile  # lets the bench find this browser's processes
                yield page
            finally:
                ctx.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def wait_live(server: Any, page: Any, timeout: float = 30.0) -> float:
    """Wait for the 3D canvas and for the client's first camera message; returns the seconds waited."""
    t0 = time.perf_counter()
    page.wait_for_selector(CANVAS, state="attached", timeout=timeout * 1000)
    while not server.get_clients():
        if time.perf_counter() - t0 > timeout:
            raise TimeoutError("the page never connected to the viser server (no client reported a camera)")
        time.sleep(0.05)
    return time.perf_counter() - t0


FRAME_COUNTER_JS = """
() => new Promise(resolve => {
  const frames = [];
  const t0 = performance.now();
  function tick(now) {
    frames.push(now);
    if (now - t0 < %(ms)d) requestAnimationFrame(tick); else resolve(frames);
  }
  requestAnimationFrame(tick);
})
"""


RENDER_COUNTER_JS = """
(ms) => new Promise(resolve => {
  const tp = window.__viserTestpoints;
  const info = tp ? tp.rendererInfo : null;
  const f0 = info ? info.render.frame : 0;
  const t0 = performance.now();
  let n = 0;
  function tick(now) {
    n++;
    if (now - t0 < ms) { requestAnimationFrame(tick); return; }
    const s = (now - t0) / 1000;
    resolve({raf: (n - 1) / s, renders: info ? (info.render.frame - f0) / s : null,
             draw_calls: info ? info.render.calls : null, triangles: info ? info.render.triangles : null});
  }
  requestAnimationFrame(tick);
})
"""


def count_renders(page: Any, seconds: float) -> dict[str, Any]:
    """Frames the page's three.js renderer draws per second (``renders``) over ``seconds``.

    viser renders on demand (react-three-fiber ``frameloop="demand"``): an idle page runs
    requestAnimationFrame at 60 Hz without drawing, so the rAF rate (``raf``) is not a frame rate;
    the renderer's own frame counter (``window.__viserTestpoints.rendererInfo``) is.  Also returns the
    draw calls and triangles of the last frame.
    """
    return dict(page.evaluate(RENDER_COUNTER_JS, int(seconds * 1000)))


def count_frames(page: Any, seconds: float) -> float:
    """Frames per second that the page renders (requestAnimationFrame) over ``seconds``."""
    frames = page.evaluate(FRAME_COUNTER_JS % {"ms": int(seconds * 1000)})
    if len(frames) < 2:
        return 0.0
    return (len(frames) - 1) / ((frames[-1] - frames[0]) / 1000.0)


def png_array(png: bytes) -> Any:
    """A PNG (a playwright screenshot) as an (H, W, 3) uint8 array."""
    import io

    import numpy as np
    from PIL import Image  # matplotlib depends on pillow

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def hex_rgb(h: str) -> tuple[int, int, int]:
    n = int(h.lstrip("#"), 16)
    return (n >> 16) & 255, (n >> 8) & 255, n & 255


def colour_pixels(img: Any, rgb: tuple[int, int, int] | str, tol: int = 40) -> int:
    """Pixels of ``img`` within ``tol`` (largest channel difference) of the colour ``rgb``."""
    import numpy as np

    c = np.array(hex_rgb(rgb) if isinstance(rgb, str) else rgb, dtype=np.int16)
    d = np.abs(np.asarray(img, dtype=np.int16) - c[None, None, :]).max(axis=2)
    return int(np.count_nonzero(d <= tol))


def element_image(locator: Any) -> Any:
    """What a person sees of an element (a screenshot of its box, overlays included)."""
    return png_array(locator.screenshot())


def canvas_has_pixels(page: Any) -> bool:
    """True if the 3D canvas has drawn something other than a single flat colour (via a screenshot)."""
    import io

    png = page.locator(CANVAS).first.screenshot()
    try:
        from PIL import Image  # matplotlib depends on pillow
    except ImportError:  # pragma: no cover
        return len(png) > 10000
    import numpy as np

    im = np.asarray(Image.open(io.BytesIO(png)).convert("RGB").resize((64, 40)))
    colours = {tuple(c) for c in im.reshape(-1, 3)}
    return len(colours) > 8
