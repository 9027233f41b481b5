"""A study's success rate (Wilson interval) and its summary.png: the rate with its interval, and for
each varied quantity the rate in bins and the figures against it, failed runs marked, so that a Monte
Carlo answers "which parameter breaks it".  Checked on numbers (the interval against scipy, its
coverage computed exactly from the binomial distribution) and on the PNG's pixels (where the interval
is drawn, which panels hold the failed and unsuccessful runs, and where along the axis)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom, binomtest

from tailsitter_fmu.studies.plot import COLOURS, write_summary_png
from tailsitter_fmu.studies.rates import FAILED, PENDING, SUCCESS, UNSUCCESSFUL, outcomes, success_rate, wilson_interval
from tailsitter_fmu.studies.study import study_from_dict
from tailsitter_fmu.studies.sweep import RunRecord

ROOT = Path(__file__).resolve().parent.parent


def test_wilson_interval_is_the_textbook_one() -> None:
    # Brown, Cai and DasGupta (2001) / any table: 0 of 10, 5 of 10, 10 of 10
    assert wilson_interval(0, 10) == (0.0, pytest.approx(0.277533, abs=1e-6))
    assert wilson_interval(5, 10) == (pytest.approx(0.236593, abs=1e-6), pytest.approx(0.763407, abs=1e-6))
    assert wilson_interval(10, 10) == (pytest.approx(0.722467, abs=1e-6), 1.0)
    for n in (1, 2, 3, 7, 20, 100, 1000):
        for k in sorted({0, 1, n // 3, n // 2, n - 1, n}):
            ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
            lo, hi = wilson_interval(k, n)
            assert (lo, hi) == (pytest.approx(ci.low, abs=1e-12), pytest.approx(ci.high, abs=1e-12)), (k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0
    with pytest.raises(ValueError):
        wilson_interval(3, 2)
    with pytest.raises(ValueError):
        wilson_interval(0, 0)


@pytest.mark.parametrize("n", [10, 40, 100])
def test_wilson_interval_covers_95_percent(n: int) -> None:
    """Exact coverage P(p in CI(K)), K ~ B(n, p), over p in [0.02, 0.98]: 95 % on average, never below
    91 % (the Wald interval p +- 1.96 sqrt(p (1 - p) / n) falls to 18 % at n = 10)."""
    k = np.arange(n + 1)
    cis = np.array([wilson_interval(int(i), n) for i in k])
    cover = np.array([binom.pmf(k, n, p)[(cis[:, 0] <= p) & (p <= cis[:, 1])].sum() for p in np.linspace(0.02, 0.98, 97)])
    assert abs(cover.mean() - 0.95) < 0.01 and cover.min() > 0.91, (cover.mean(), cover.min())


# --- a synthetic Monte Carlo: mass above 1.15 x nominal breaks the flight, kf below 0.85 x fails it -

MASS, KF = 0.438, 4.48e-6
BREAK = 1.15  # mass / nominal above which the error exceeds the 2 m of a success


def monte_carlo() -> tuple:
    study = study_from_dict({
        "study": {"name": "mc", "kind": "scenario", "seed": 7, "samples": 60,
                  "figures": ["success", "max_position_error", "peak_elevon_deg"]},
        "scenario": {"name": "transition"},
        "vary": {"mass": {"dist": "uniform", "low": 0.8, "high": 1.2, "relative": True},
                 "kf": {"dist": "uniform", "low": 0.7, "high": 1.3, "relative": True},
                 "Cd0": {"dist": "uniform", "low": 0.8, "high": 1.2, "relative": True}}})
    records = []
    for r in study.plan():
        m, kf = r.values["mass"] / MASS, r.values["kf"] / KF
        if kf < 0.85:
            records.append(RunRecord(r.id, r.index, "failed", r.values, {f: None for f in study.figures}, "diverged"))
            continue
        err = 0.5 + 30.0 * max(0.0, m - (BREAK - 0.05))   # 2 m at BREAK
        records.append(RunRecord(r.id, r.index, "ok", r.values, {"success": float(err <= 2.0), "max_position_error": err,
                                                                 "peak_elevon_deg": 20.0 + 10.0 * (m - 1.0)}))
    records.append(RunRecord("pending", len(records), "pending", {"mass": MASS, "kf": KF, "Cd0": 0.1}))
    return study, records


def test_outcomes_and_the_rate_count_failed_runs_and_not_pending_ones() -> None:
    study, records = monte_carlo()
    codes = outcomes(records, study.figures)
    expect = []
    for r in records:
        if r.status == "pending":
            expect.append(PENDING)
        elif r.status == "failed":
            expect.append(FAILED)
        else:
            expect.append(SUCCESS if r.figures["success"] == 1.0 else UNSUCCESSFUL)
    assert codes.tolist() == expect
    rate = success_rate(records, study.figures)
    n_s = expect.count(SUCCESS)
    assert (rate.k, rate.n) == (n_s, len(records) - 1) and 0 < expect.count(FAILED) and 0 < expect.count(UNSUCCESSFUL)
    assert rate.interval == wilson_interval(n_s, len(records) - 1)
    assert rate.text().startswith(f"success rate {n_s}/{len(records) - 1} = ")
    # a study without the success figure: the rate of completed runs
    done = success_rate(records, ["max_position_error"])
    assert (done.k, done.n, done.label) == (len(records) - 1 - expect.count(FAILED), len(records) - 1, "completed")


def _near(img: np.ndarray, colour: str, tol: int = 40) -> np.ndarray:
    c = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)], dtype=np.int16)
    return np.abs(img.astype(np.int16) - c).max(axis=2) <= tol


def test_monte_carlo_summary_shows_which_parameter_breaks_it(tmp_path: Path, artifacts_dir: Path) -> None:
    from PIL import Image

    study, records = monte_carlo()
    out = tmp_path / "summary.png"
    panels = write_summary_png(study, records, out)
    img = np.asarray(Image.open(out).convert("RGB"))
    (artifacts_dir / "study_summary_monte_carlo.png").write_bytes(out.read_bytes())
    assert set(panels) == {"rate", "rate:mass", "rate:kf", "rate:Cd0", "hist:max_position_error", "hist:peak_elevon_deg",
                           "max_position_error:mass", "max_position_error:kf", "max_position_error:Cd0",
                           "peak_elevon_deg:mass", "peak_elevon_deg:kf", "peak_elevon_deg:Cd0"}

    def crop(name: str) -> tuple[np.ndarray, object]:
        p = panels[name]
        return img[p.y0 + 2:p.y1 - 2, p.x0 + 2:p.x1 - 2], p

    # the overall rate: the black interval spans [lo, hi] of the axis, to within the caps' thickness
    rate = success_rate(records, study.figures)
    lo, hi = rate.interval
    sub, p = crop("rate")
    col = int(round(p.pixel(0.0, 0.0)[0])) - p.x0 - 2
    rows = np.flatnonzero(_near(sub[:, col - 1:col + 2], "#000000", 60).any(axis=1))
    assert rows.size, "no interval drawn in the rate panel"
    top, bottom = rows.min() + p.y0 + 2, rows.max() + p.y0 + 2
    assert abs(top - p.pixel(0.0, hi)[1]) <= 4 and abs(bottom - p.pixel(0.0, lo)[1]) <= 4, (top, bottom, p)

    def columns_with(name: str, colour: str) -> tuple[np.ndarray, object]:
        sub, p = crop(name)
        cols = np.flatnonzero(_near(sub, colour).sum(axis=0) > 0) + p.x0 + 2
        return cols, p

    # failed runs (red) sit at kf < 0.85 nominal, unsuccessful ones (orange) at mass > BREAK x nominal
    red, p = columns_with("rate:kf", COLOURS[FAILED])
    edge = p.pixel(0.85 * KF, 0.0)[0]
    assert red.size and red.max() <= edge + 5, (red.max(), edge)
    orange, p = columns_with("rate:mass", COLOURS[UNSUCCESSFUL])
    edge = p.pixel(BREAK * MASS, 0.0)[0]
    assert orange.size and orange.min() >= edge - 5, (orange.min(), edge)
    blue, p = columns_with("max_position_error:mass", COLOURS[SUCCESS])
    assert blue.size and blue.max() <= p.pixel(BREAK * MASS, 0.0)[0] + 5   # successes only below the threshold
    orange, _ = columns_with("max_position_error:mass", COLOURS[UNSUCCESSFUL])
    assert orange.size and orange.min() >= edge - 5
    # against a quantity that breaks nothing, the unsuccessful runs spread over the axis
    orange, p = columns_with("max_position_error:Cd0", COLOURS[UNSUCCESSFUL])
    assert orange.size and orange.max() - orange.min() > 0.4 * (p.x1 - p.x0)
    red, p = columns_with("peak_elevon_deg:Cd0", COLOURS[FAILED])
    assert red.size and red.max() - red.min() > 0.4 * (p.x1 - p.x0)
    # the binned rate against kf: the bin of the lowest kf is far below the bin of the highest
    sub, p = crop("rate:kf")
    black = _near(sub, "#000000", 60)
    left, right = black[:, : black.shape[1] // 5], black[:, -black.shape[1] // 5:]
    assert left.any() and right.any()
    assert np.flatnonzero(left.any(axis=1)).max() > np.flatnonzero(right.any(axis=1)).max() + 20


def test_grid_summaries_say_the_rate_in_the_title(tmp_path: Path) -> None:
    """The other layouts keep their panels (heat maps, lines, bars) and give the rate in the title."""
    from PIL import Image

    study = study_from_dict({"study": {"name": "g", "kind": "trim", "figures": ["max_speed", "hover_omega"]},
                             "vary": {"mass": {"values": [0.3, 0.4, 0.5]}}})
    records = [RunRecord(r.id, r.index, "ok" if i else "failed", r.values,
                         {"max_speed": 30.0 + i, "hover_omega": 700.0 + i} if i else {}, None if i else "x")
               for i, r in enumerate(study.plan())]
    panels = write_summary_png(study, records, tmp_path / "s.png")
    assert set(panels) == {"max_speed", "hover_omega"}
    img = np.asarray(Image.open(tmp_path / "s.png").convert("RGB"))
    assert _near(img, COLOURS[FAILED]).sum() > 20   # the failed run is marked
    assert success_rate(records, study.figures).text() == "completed rate 2/3 = 0.667 (95 % Wilson interval 0.208 to 0.939)"
