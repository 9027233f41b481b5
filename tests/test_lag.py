"""The controller and the actuator lags: the gains are designed on the paper's (lag-free) model, and the
schedule's closed loops with the FMU's lags and the co-simulation hold put back stay stable with a
margin (flight/lag.py, docs/control.md)."""

from __future__ import annotations

import numpy as np
import pytest

from tailsitter_fmu.flight.control import build_schedule
from tailsitter_fmu.flight.lag import check_lags, lagged_loop
from tailsitter_fmu.linearize import linearize, paper_model
from tailsitter_fmu.parameters import default_parameters
from tailsitter_fmu.flight.control import TrimTable

P = default_parameters()
HOLD = 0.005   # s: half the 10 ms communication step (zero-order hold)


@pytest.fixture(scope="module")
def schedule(unpacked):
    return build_schedule(unpacked, P, 14.0)


def test_the_design_model_is_the_paper_s_whatever_the_parameters_ask(unpacked) -> None:
    """With the lags on, d(der(u))/d(omega) would be 0: the linearisation is of the lag-free model."""
    op = TrimTable.build(P).at(6.0)
    a = linearize(unpacked, P, op)
    b = linearize(unpacked, {**P, "actuator_dynamics": 1, "ground_contact": 1}, op)
    assert np.array_equal(a.A, b.A) and np.array_equal(a.B, b.B) and np.abs(a.B).max() > 1.0
    assert paper_model({"actuator_dynamics": 1, "mass": 1.0}) == {"actuator_dynamics": 0, "ground_contact": 0, "mass": 1.0}


def test_the_lagged_loop_of_a_first_order_plant_is_the_textbook_one() -> None:
    """x' = u, u = -k x through a lag tau: s^2 tau + s + k = 0; the Pade delay adds its pole at -2/T."""
    k, tau, T = 4.0, 0.1, 0.02
    ev = np.sort_complex(np.linalg.eigvals(lagged_loop(np.zeros((1, 1)), np.ones((1, 1)), np.array([[k]]), [tau])))
    assert np.allclose(ev, np.sort_complex(np.roots([tau, 1.0, k])))
    ev = np.linalg.eigvals(lagged_loop(np.zeros((1, 1)), np.ones((1, 1)), np.array([[k]]), [tau], delay=T))
    # (tau s + 1)(s)(1 + sT/2) + k (1 - sT/2) = 0
    assert np.allclose(np.sort_complex(ev), np.sort_complex(np.roots([tau * T / 2, tau + T / 2, 1.0 - k * T / 2, k])))


def test_every_scheduled_loop_is_stable_with_the_lags_and_the_hold(schedule) -> None:
    c = check_lags(schedule, P["tau_omega"], P["tau_delta"], delay=HOLD)
    assert np.all(c.max_real < -0.5), c.max_real      # the slowest closed-loop mode barely moves (-0.67 1/s)
    assert c.margin.min() > 4.0, c.margin              # 4.2 x the time constants before any point goes unstable
    assert c.damping.min() > 0.3, c.damping            # from 0.57 without lags to 0.31 at 14 m/s
    assert np.all(c.damping_nominal > 0.5)


def test_the_margin_is_real(schedule) -> None:
    """Negative control: at hover, time constants 5 x the defaults destabilise the loop."""
    c = check_lags(schedule, 5 * P["tau_omega"], 5 * P["tau_delta"], delay=HOLD)
    assert c.max_real[0] > 0 and c.margin[0] < 1.0
