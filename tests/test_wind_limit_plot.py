"""examples/studies/mavion/wind_limit_plot.py, the figure of docs/sitl.md "Up to what wind does it land?":
the rates it counts from a study's journal, and the phi-trim elevon it plots, on known answers."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "examples" / "studies" / "mavion"))
import wind_limit_plot as plot  # noqa: E402


def _journal(path: Path, records: list[dict]) -> Path:
    lines = [json.dumps({"journal": "tailsitter-sweep", "version": 1})]
    lines += [json.dumps(r) for r in records]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_rates_count_each_flight_once_failed_as_not_landed(tmp_path: Path) -> None:
    def rec(i: str, speed: float, status: str, success: float | None) -> dict:
        return {"id": i, "status": status, "values": {"wind.speed": speed, "wind.from_deg": 10.0},
                "figures": {} if success is None else {"success": success}}

    j = _journal(tmp_path / "runs.jsonl", [
        rec("a", 0.0, "ok", 1.0), rec("b", 0.0, "ok", 1.0),
        rec("c", 3.0, "ok", 0.0), rec("d", 3.0, "failed", None), rec("e", 3.0, "ok", 1.0),
        rec("d", 3.0, "ok", 1.0),          # d retried (--retry-failed): its last record counts
        rec("f", 6.0, "pending", None),    # not flown yet: not counted
    ])
    assert plot.rates(j) == [(0.0, 2, 2), (3.0, 2, 3)]


def test_hover_trim_is_level_flight_at_the_wind_speed() -> None:
    """Hover in still air needs no elevon; the largest deflection of the default MAVion is docs/model.md's
    28.4 deg at theta = 35 deg, inside delta_max; with Cla = pi the trims exceed delta_max (28.6 deg)."""
    V, d, th, dmax = plot.hover_trim(None)
    assert V[0] == pytest.approx(0.0, abs=1e-6) and d[0] == pytest.approx(0.0, abs=1e-6)
    assert th[0] == pytest.approx(90.0, abs=1e-6)
    k = int(np.argmax(d))
    assert d[k] == pytest.approx(28.4, abs=0.05) and th[k] == pytest.approx(35.0, abs=0.2)
    assert dmax == pytest.approx(math.degrees(0.5)) and d.max() < dmax
    _, d_pi, _, _ = plot.hover_trim({"Cla": math.pi})
    assert d_pi.max() > dmax


def test_the_figure_shows_the_rates_and_both_trim_curves(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The PNG docs/sitl.md shows, read back as pixels: in the top panel the rate's blue points sit high on the
    left (landed at 0-3 m/s) and low on the right (not at 4-6 m/s); the bottom panel has the default's blue
    and the Cla = pi red phi-trim curves."""
    from matplotlib.image import imread

    recs = [{"id": f"{s}-{i}", "status": "ok", "values": {"wind.speed": float(s), "wind.from_deg": 45.0 * i},
             "figures": {"success": 1.0 if s <= 3 else 0.0}} for s in range(7) for i in range(2)]
    j = _journal(tmp_path / "runs.jsonl", recs)
    out = tmp_path / "fig" / "wind.png"
    monkeypatch.setattr(sys, "argv", ["wind_limit_plot.py", str(j), "--out", str(out)])
    plot.main()
    img = imread(out)[..., :3]
    h, w = img.shape[:2]

    def near(rgb: tuple[float, float, float]) -> np.ndarray:
        return np.abs(img - np.array(rgb)).max(axis=2) < 0.1

    blue, red = near((0.122, 0.467, 0.706)), near((0.839, 0.153, 0.157))
    top = blue[: h // 2]
    rows, cols = np.nonzero(top)
    left, right = cols < w * 0.4, cols > w * 0.7
    assert left.sum() > 50 and right.sum() > 50, (left.sum(), right.sum())
    assert rows[left].mean() < rows[right].mean() - h / 8          # high on the left, low on the right
    assert blue[h // 2:].sum() > 200 and red[h // 2:].sum() > 200 and red[: h // 2].sum() < 20
