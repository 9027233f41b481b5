"""The wind-tunnel fit's noise models (identify/noise.py) and the coverage of its intervals when a
balance's noise grows with the load (issue 26):

* known answers: a large campaign with constant, load-proportional and mixed noise of known size gives
  back the model (BIC) and its sizes (a, b) within their standard errors;
* coverage: COVERAGE campaigns per noise model, each of its own vehicle (not the MAVion), measured
  through the FMU (examples/identification/windtunnel_coverage.py's campaigns, its seeds): the count of
  intervals holding the truth, per parameter and in all, within the two-sided 99 % acceptance regions
  (identify/coverage.py: binomial per parameter; the total with the estimates' correlation within a
  campaign); the constant-weight fit (before the noise models) fails them on load-proportional and
  mixed noise, so the check can fail (the study's 200 campaigns: docs/identification.md);
* the acceptance regions themselves against exact binomial figures;
* the report says which model it found and checks it against the HC3 sandwich.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from tailsitter_fmu.identify import campaign, noise, synthetic, windtunnel
from tailsitter_fmu.identify.coverage import acceptance, campaign_counts, total_acceptance
from tailsitter_fmu.parameters import with_overrides

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "examples" / "identification"))
import windtunnel_coverage as study  # noqa: E402

TRUE = dict(Cd0=0.12, Cy0=0.13, Cla=5.9, ac_offset=-0.025, xi_f=0.30, xi_m=0.72, kf=4.7e-6, km=2.6e-7)
COVERAGE = 60          # campaigns per noise model (the study: 200)
REPLICATES = 4         # the known-answer campaign: the standard design this many times (1232 rows)


@pytest.fixture(scope="module")
def large(unpacked) -> tuple[np.ndarray, np.ndarray]:
    """(conditions, the FMU's wrench) of the standard design REPLICATES times, vehicle TRUE."""
    cond = np.vstack([synthetic.standard_conditions()] * REPLICATES)
    return cond, synthetic.fmu_wrench(unpacked, with_overrides(None, TRUE), cond)


@pytest.mark.parametrize("model, floor, share, expect", [
    ("constant", (0.01, 5e-4), 0.0, {c: "constant" for c in campaign.WRENCH}),
    ("proportional", (0.0, 0.0), 0.01, {c: "proportional" for c in campaign.WRENCH}),
    # F_x's loads are large (its floor is invisible under 1 %), F_y's small (1 % of them under the floor)
    ("mixed", (0.002, 1e-4), 0.01, {"F_z": "mixed", "M_x": "mixed", "M_y": "mixed", "M_z": "mixed"}),
])
def test_the_noise_model_and_its_size_come_back(large, model, floor, share, expect) -> None:
    cond, clean = large
    a = np.array([floor[0]] * 3 + [floor[1]] * 3)
    data = synthetic.noisy_load(clean, a, share, 7)
    fit = windtunnel.identify(campaign.from_arrays(cond, data), with_overrides(None, {})).fit
    for k, c in enumerate(fit.components):
        found = noise.best(fit.candidates[k])
        if c in expect:
            assert found.kind == expect[c], (c, [(m.kind, round(m.bic, 1)) for m in fit.candidates[k]])
        m = fit.noise[k]                 # the weights' (mixed) fit: its a and b against the truth
        assert m.kind == "mixed"
        if share > 0.0 and c in expect:
            assert abs(m.b - share) < 4.0 * m.se_b and abs(m.b / share - 1.0) < 0.15, (c, m)
        if a[k] > 0.0 and c in expect:
            assert abs(m.a - a[k]) < 4.0 * m.se_a and abs(m.a / a[k] - 1.0) < 0.15, (c, m)
        if a[k] == 0.0:                  # no floor where there is none: 0, or within 4 standard errors of it
            assert m.a == 0.0 or m.a < 4.0 * m.se_a, (c, m)
        if share == 0.0:                 # no growth where there is none
            assert m.b == 0.0 or m.b < 4.0 * m.se_b, (c, m)
    t = np.array([TRUE[n] for n in fit.names])
    assert np.all(np.abs(fit.estimate - t) <= 4.0 * fit.se), dict(zip(fit.names, (fit.estimate - t) / fit.se))


@pytest.fixture(scope="module")
def campaigns(unpacked) -> dict[str, list]:
    return {m: study.campaigns(m, COVERAGE, unpacked) for m in study.MODELS}


@pytest.mark.parametrize("model", list(study.MODELS))
def test_intervals_hold_the_truth_at_their_rate_for_every_noise_model(campaigns, model) -> None:
    """COVERAGE campaigns (seeds 100000 m + k): per parameter the count within its binomial 99 % region
    ([52, 60] of 60), the total within the region of the correlated count; measured with the study's 200
    per model: 95.9 %, 94.0 %, 94.7 % (docs/identification.md)."""
    res = study.coverage(campaigns[model], None)
    hits = res["hits"]
    lo, hi = acceptance(COVERAGE)
    tlo, thi = total_acceptance(COVERAGE, res["corr"])
    counts = hits.sum(axis=0)
    assert np.all((counts >= lo) & (counts <= hi)), dict(zip(res["names"], counts))
    assert tlo <= hits.sum() <= thi, (int(hits.sum()), tlo, thi)


@pytest.mark.parametrize("model", ["proportional", "mixed"])
def test_constant_weights_fail_the_check_when_the_noise_grows_with_the_load(campaigns, model) -> None:
    """The control: a constant noise per channel (the fit before the noise models) on the same campaigns
    misses the truth far more often than 5 % (the study: 83.8 % and 71.3 % coverage)."""
    res = study.coverage(campaigns[model], ("constant",))
    tlo, _ = total_acceptance(COVERAGE, res["corr"])
    assert res["hits"].sum() < tlo, (int(res["hits"].sum()), tlo)


def test_the_acceptance_regions() -> None:
    """Exact binomial tails (scipy's bdtr) and, for independent estimates, the total's region equals the
    binomial one of n p values; correlated estimates widen it."""
    from scipy.special import bdtr

    for n in (40, 60, 200, 1600):
        lo, hi = acceptance(n)
        assert bdtr(lo - 1, n, 0.95) <= 0.005 < bdtr(lo, n, 0.95)
        assert 1.0 - bdtr(hi, n, 0.95) <= 0.005 < 1.0 - bdtr(hi - 1, n, 0.95)
    assert acceptance(60) == (52, 60)
    one = campaign_counts(np.eye(8))
    assert abs(one @ np.arange(9) - 8 * 0.95) < 0.01
    ilo, ihi = total_acceptance(200, np.eye(8))
    blo, bhi = acceptance(1600)
    assert abs(ilo - blo) <= 2 and abs(ihi - bhi) <= 2
    clo, chi = total_acceptance(200, np.full((8, 8), 0.9) + 0.1 * np.eye(8))
    assert clo < ilo - 10 and chi > ihi + 10


def test_the_report_names_the_noise_model_and_checks_it(large) -> None:
    cond, clean = large
    data = synthetic.noisy_load(clean, np.array([0.002] * 3 + [1e-4] * 3), 0.01, 3)
    res = windtunnel.identify(campaign.from_arrays(cond, data), with_overrides(None, {}))
    text = windtunnel.report(res, "test")
    for c in ("F_z", "M_x", "M_y", "M_z"):
        line = next(x for x in text.splitlines() if x.strip().startswith(c + " ") and "noise model found" in x)
        assert "% of the load + " in line and "(mixed)" in line, line
    assert "Sandwich check (HC3" in text and "Determined (the 95 % interval within +-5 % of the estimate)" in text
