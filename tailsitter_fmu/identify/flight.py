"""The flight fit: an equation-error fit of the measured specific force and angular acceleration to
the model, given the logged attitude, velocity, rates and actuators (flight_data.py).

    specific force:        S[a]    =  S[F(theta) / m]                         (Eq. 99, first row)
    angular acceleration:  D[w]    =  K[J^-1 (M(theta) - w x J w)]            (Eq. 99, second row)

``F, M`` are the model's wrench (regressors.py), ``S`` the smoother, ``D`` the differentiator and
``K`` its interval weights (the same filter on both sides, flight_data.py).  It estimates the
wind-tunnel parameters, the damping phi_mw_* and the inertias Jxx, Jyy, Jzz (Jxz and phi on
request).  The mass is taken as given (it is weighed): the specific force fixes the force-side
parameters relative to it.  The inertias' scale: the moment equation ``J dw/dt + w x J w = M`` is
unchanged when J and every moment-only parameter (ac_offset's moments, phi_mw_*, km) are multiplied
by the same factor, except for the moments whose scale is set elsewhere: the half-wing forces'
lever arms ``[a_i x] A_i`` and the thrust's ``[p_i x] T_i`` (set by the force-side parameters and
the geometry), the gyroscopic and spin-up torques (Jpx, Jpn).  Those fix J's scale; without them
(differential lift or thrust) only its ratios and the moment parameters over J are determined,
which the rank check then says.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from . import catalog, velocity_error
from .constraints import DEFAULT_MARGIN, bound_constraints, phi_constraints, relevant
from .flight_data import ACTUATORS, DEFAULT_WINDOW, FlightSamples, apply, apply_intervals, samples
from .lsq import Fit, Model, Problem, fit
from .regressors import Regressors, coefficients, regressors

COMPONENTS = ("accel_x", "accel_y", "accel_z", "angacc_x", "angacc_y", "angacc_z")
JACKKNIFE_BLOCKS = 10   # the block jackknife's blocks (docs/identification.md, "Standard errors")
# a log's IMU scale factors, one standard uncertainty: the accelerometer's after a calibration (ArduPilot's
# INS_ACCSCAL, 0.2 %), the gyro's, which nothing calibrates (a MEMS datasheet's +-0.5 % as a uniform spread, 0.3 %)
LOG_IMU_SCALE_SD = (0.002, 0.003)
LOG_VELOCITY_SD = 0.05        # m/s per axis: a logged (EKF) velocity's error (docs/identification.md)
LOG_SIDESLIP_SCALE_SD = 0.015  # the logged lateral air velocity's shortfall, one standard uncertainty
VELOCITY_TAU = 1.2            # s: the correlation time of that error (measured: 1.0-1.5 s)
VELOCITY_DRAWS = 4            # draws of it (each one more fit from the estimate)
VELOCITY_SEED = 26


@dataclass
class FlightResult:
    samples: list[FlightSamples]
    fit: Fit
    params: dict[str, float]
    fixed: tuple[str, ...]
    times: np.ndarray            # (N,) time of each fitted sample
    segment: np.ndarray          # (N,) which flight each sample comes from
    notes: list[str]
    margin: float


J_ENTRIES = ("Jxx", "Jyy", "Jzz", "Jxy", "Jxz", "Jyz")
_E = np.zeros((6, 3, 3))
for _k, (_i, _j) in enumerate(((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
    _E[_k, _i, _j] = _E[_k, _j, _i] = 1.0


def _inertia(p: Mapping[str, complex]) -> np.ndarray:
    return np.array([[p["Jxx"], p["Jxy"], p["Jxz"]], [p["Jxy"], p["Jyy"], p["Jyz"]], [p["Jxz"], p["Jyz"], p["Jzz"]]])


def _dot(X: np.ndarray, b: np.ndarray) -> np.ndarray:
    """X @ b without turning a real X into a complex copy for a complex b."""
    if np.iscomplexobj(b) and not np.iscomplexobj(X):
        return X @ b.real + 1j * (X @ b.imag)
    return X @ b


class _Segment:
    """One flight's filtered regressors: the fitted values are linear in the lifted coefficients and
    in the inertia's entries once the flow is filtered (the filters are linear), so the filtering is
    done once per value of phi (the only parameter inside eta)."""

    def __init__(self, s: FlightSamples, params: Mapping[str, float]) -> None:
        self.s = s
        self.m = params["mass"]
        self.reg_out = regressors(s.flow_out, params)
        self.reg_m = regressors(s.flow_minus, params)
        self.reg_p = self.reg_m if s.flow_minus is s.flow_plus else regressors(s.flow_plus, params)
        v = s.valid
        om = s.omega
        self.measured = np.hstack([apply(s.S, s.accel)[v], apply(s.D, om)[v]])
        gyro = np.cross(om[:, None, :], np.einsum("eij,nj->nei", _E, om))      # (N, 6, 3): w x (E_e w)
        self.gyro = self._moment_filter(gyro, gyro)[v]                          # (Nv, 6, 3)
        # the parts without eta, filtered once
        self.Fp = self._force_filter(self.reg_m.Xp, self.reg_p.Xp, self.reg_out.Xp)
        g0 = [r.g0[..., None] for r in (self.reg_m, self.reg_p, self.reg_out)]
        self.F0 = self._force_filter(*g0)[..., 0]
        self.Mp = self._moment_filter(self.reg_m.Xp[:, 3:], self.reg_p.Xp[:, 3:])[v]
        self.M0 = self._moment_filter(self.reg_m.g0[:, 3:], self.reg_p.g0[:, 3:])[v]
        self._cache: tuple[float, tuple] | None = None

    def _force_filter(self, minus: np.ndarray, plus: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The model's specific force (N, 6, k) columns filtered as the measured one: smoothed at the
        samples (an accelerometer), or, from a differentiated velocity, averaged over the intervals in
        NED axes with the derivative's weights and turned back into each sample's body axes."""
        v = self.s.valid
        if not self.s.velocity_force:
            return apply(self.s.S, out[:, :3])[v] / self.m
        R = self.s.R
        ned = self._moment_filter(np.einsum("nij,njk->nik", R, minus[:, :3]), np.einsum("nij,njk->nik", R, plus[:, :3]))
        return np.einsum("nji,njk->nik", R[v], ned[v]) / self.m

    def _moment_filter(self, at_minus: np.ndarray, at_plus: np.ndarray) -> np.ndarray:
        intervals = 0.5 * (at_plus[:-1] + at_minus[1:])     # trapezoid of each step with its own input
        return apply_intervals(self.s.K, intervals, self.s.n)

    def _eta_part(self, phi: float) -> tuple:
        """The filtered freestream columns at phi, and their derivatives with respect to phi."""
        v = self.s.valid

        def part(reg: Regressors, weights: np.ndarray) -> np.ndarray:
            return weights[:, None, None] * reg.Xq

        def eta_and_rate(reg: Regressors) -> tuple[np.ndarray, np.ndarray]:
            eta = reg.eta(phi)
            return eta, np.divide(0.5 * reg.bw2, eta, out=np.zeros_like(eta), where=eta > 0.0)

        eo, do = eta_and_rate(self.reg_out)
        em, dm = eta_and_rate(self.reg_m)
        ep, dp = (em, dm) if self.reg_p is self.reg_m else eta_and_rate(self.reg_p)
        F = self._force_filter(part(self.reg_m, em), part(self.reg_p, ep), part(self.reg_out, eo))
        dF = self._force_filter(part(self.reg_m, dm), part(self.reg_p, dp), part(self.reg_out, do))
        M = self._moment_filter(part(self.reg_m, em)[:, 3:], part(self.reg_p, ep)[:, 3:])[v]
        dM = self._moment_filter(part(self.reg_m, dm)[:, 3:], part(self.reg_p, dp)[:, 3:])[v]
        return F, dF, M, dM

    def filtered(self, phi: complex) -> tuple:
        """(F, F0, M, M0): the filtered force and moment columns at phi; a complex phi (a complex step)
        through the derivatives at its real part: exact to the step's second order, i.e. round-off."""
        re = float(np.real(phi))
        if self._cache is None or self._cache[0] != re:
            F, dF, M, dM = self._eta_part(re)
            self._cache = (re, (F + self.Fp, dF, M + self.Mp, dM))
        F, dF, M, dM = self._cache[1]
        if isinstance(phi, complex) and np.imag(phi) != 0.0:
            F, M = F + 1j * np.imag(phi) * dF, M + 1j * np.imag(phi) * dM
        return F, self.F0, M, self.M0

    def model(self, p: Mapping[str, complex]) -> np.ndarray:
        F, F0, M, M0 = self.filtered(p["phi"])
        beta = coefficients(p)
        Jm = _inertia(p)
        jv = np.array([p[n] for n in J_ENTRIES])
        torque = _dot(M, beta) + M0 - _dot(self.gyro.transpose(0, 2, 1), jv)
        try:
            Jinv = np.linalg.inv(Jm)
        except np.linalg.LinAlgError:       # a trial step onto a singular J: no fitted values (a trial refused)
            Jinv = np.full((3, 3), np.nan)
        return np.hstack([_dot(F, beta) + F0, torque @ Jinv.T])


def _alternative(cols: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The flight's columns with its actuators' alternative history between their samples (*_alt)."""
    out = dict(cols)
    for a in ACTUATORS:
        out[a] = np.asarray(cols[f"{a}_alt"])
    notes = getattr(cols, "notes", ())
    return type(cols)(out, notes) if hasattr(cols, "notes") else out


def identify(flights: list[Mapping[str, np.ndarray]] | Mapping[str, np.ndarray], params: Mapping[str, float],
             fix: list[str] | None = None, free: list[str] | None = None, window: float = DEFAULT_WINDOW,
             t0: float | None = None, t1: float | None = None, margin: float = DEFAULT_MARGIN,
             sources: list[str] | None = None, imu_scale_sd: tuple[float, float] = (0.0, 0.0),
             velocity_sd: float = 0.0, sideslip_scale_sd: float = 0.0) -> FlightResult:
    """Fit one or more flights (column dicts, flight_data.py); ``params`` are the given values;
    ``imu_scale_sd``: the standard uncertainties of the accelerometer's and the gyro's scale factors
    (fractions), in the intervals (the measured specific force and angular acceleration scaled);
    ``velocity_sd`` (m/s) and ``sideslip_scale_sd`` (a fraction): the errors of a logged (EKF) velocity, in the
    intervals (velocity_error.py: VELOCITY_DRAWS draws of a Gauss-Markov noise of correlation time VELOCITY_TAU,
    and the lateral air velocity scaled)."""
    if isinstance(flights, Mapping):
        flights = [flights]
    if not flights:
        raise catalog.IdentificationError("no flight to fit")
    sources = sources or [f"flight {k + 1}" for k in range(len(flights))]
    fix, free = list(fix or []), list(free or [])
    names = catalog.free_set(catalog.FLIGHT, catalog.FLIGHT_OPTIONAL, fix, free)
    if not margin > 0.0:
        raise catalog.IdentificationError(f"the positive-definiteness margin {margin:g} must be > 0")
    if not window > 0.0:
        raise catalog.IdentificationError(f"the filter window {window:g} s must be > 0")
    if t0 is not None and t1 is not None and not t1 > t0:
        raise catalog.IdentificationError(f"the time range --from {t0:g} --to {t1:g} is empty")
    segs = [samples(c, params, window, t0, t1, src) for c, src in zip(flights, sources)]
    parts = [_Segment(s, params) for s in segs]
    y = np.vstack([g.measured for g in parts])

    def model(p: Mapping[str, complex]) -> np.ndarray:
        return np.vstack([g.model(p) for g in parts])

    alternatives = ()
    if any(all(f"{a}_alt" in c for a in ACTUATORS) for c in flights):
        alt_parts = [_Segment(replace(samples(_alternative(c), params, window, t0, t1, src), valid=s.valid), params)
                     if all(f"{a}_alt" in c for a in ACTUATORS) else g
                     for c, src, s, g in zip(flights, sources, segs, parts)]

        def alt_model(p: Mapping[str, complex]) -> np.ndarray:
            return np.vstack([g.model(p) for g in alt_parts])

        alternatives = (alt_model,)

    if not (velocity_sd >= 0.0 and sideslip_scale_sd >= 0.0):
        raise catalog.IdentificationError(f"the velocity's uncertainties {velocity_sd:g} m/s, {sideslip_scale_sd:g} "
                                          "must be >= 0")

    def redrawn(columns: list[list[Mapping[str, np.ndarray]]]) -> tuple[Model, ...]:
        """The model on each set of the flights' columns drawn again (the samples kept valid as the fit's)."""
        models = []
        for cs in columns:
            segs_k = [_Segment(replace(samples(c, params, window, t0, t1, src), valid=s.valid), params)
                      for c, src, s in zip(cs, sources, segs)]
            models.append(lambda p, g=segs_k: np.vstack([x.model(p) for x in g]))
        return tuple(models)

    input_errors = []
    if velocity_sd > 0.0:
        per_flight = [velocity_error.noise_draws(c, velocity_sd, VELOCITY_TAU, VELOCITY_DRAWS, VELOCITY_SEED + k)
                      for k, c in enumerate(flights)]
        input_errors.append(("velocity noise", redrawn([list(d) for d in zip(*per_flight)])))
    if sideslip_scale_sd > 0.0:
        input_errors.append(("sideslip", redrawn([[velocity_error.sideslip_scaled(c, -sideslip_scale_sd)
                                                   for c in flights]])))
    cons = relevant(phi_constraints(params, margin) + bound_constraints(params), names)
    shortest = max(s.window for s in segs)
    what = "the flight" if len(segs) == 1 else f"the {len(segs)} flights"
    acc_sd, gyro_sd = imu_scale_sd
    if not (acc_sd >= 0.0 and gyro_sd >= 0.0):
        raise catalog.IdentificationError(f"the IMU's scale uncertainties {acc_sd:g}, {gyro_sd:g} must be >= 0")
    systematic = tuple((np.hstack([y[:, :3] * a, y[:, 3:] * g]), sd)
                       for a, g, sd in ((1.0, 0.0, acc_sd), (0.0, 1.0, gyro_sd)) if sd > 0.0)
    f = fit(Problem(names, dict(params), model, y, COMPONENTS, cons, colored=shortest, what=what,
                    groups=(0, 0, 0, 1, 1, 1), jackknife=JACKKNIFE_BLOCKS, alternatives=alternatives,
                    systematic=systematic, input_errors=tuple(input_errors)))
    times = np.concatenate([s.time[s.valid] for s in segs])
    seg = np.concatenate([np.full(int(np.count_nonzero(s.valid)), k) for k, s in enumerate(segs)])
    notes = sorted({n for s in segs for n in s.notes})
    h = min(s.h for s in segs)
    notes.append(f"standard errors: corrected for coloured residuals (Morelli and Klein 1997), the residuals' "
                 f"autocorrelation over {f.colored_lag} samples ({f.colored_lag * h:.3g} s), and the delete-a-block "
                 f"jackknife over {JACKKNIFE_BLOCKS} blocks of {len(times) // JACKKNIFE_BLOCKS} samples: each "
                 "interval from the wider of the two" + (f" (the jackknife's: {', '.join(f.jackknifed)})"
                                                         if f.jackknifed else " (the coloured-residual one: all)"))
    if f.se_systematic is not None:
        notes.append(f"the IMU's scale factors known to {100 * acc_sd:.2g} % (accelerometer) and {100 * gyro_sd:.2g} % "
                     "(gyro), one standard uncertainty each, in the intervals (the measured specific force and angular "
                     "acceleration scaled): " + ", ".join(f"{n} {100 * u / abs(e):.2g} %" for n, u, e in
                                                          zip(f.names, f.se_systematic, f.estimate) if e != 0.0))
    for label, what_err in (("velocity noise", f"the logged velocity's error (the EKF's), {100 * velocity_sd:.3g} cm/s "
                             f"rms per axis correlated over {VELOCITY_TAU:g} s, {VELOCITY_DRAWS} draws"),
                            ("sideslip", f"the logged lateral air velocity {100 * sideslip_scale_sd:.3g} % short (an EKF "
                             "that fuses a zero sideslip in forward flight)")):
        if label in f.se_inputs:
            notes.append(f"{what_err}, in the intervals: " + ", ".join(
                f"{n} {100 * u / abs(e):.2g} %" for n, u, e in zip(f.names, f.se_inputs[label], f.estimate) if e != 0.0))
    if f.se_between is not None:
        big = [(n, 100 * u / abs(e)) for n, u, e in zip(f.names, f.se_between, f.estimate) if e != 0.0]
        notes.append("the actuators between their logged samples: the estimates with the other history the log allows "
                     "(logs/servo_rate.py: linear where reconstructed from the controllers' outputs, the nearest sample "
                     "held elsewhere) differ by " + ", ".join(f"{n} {x:.2g} %" for n, x in big)
                     + ": taken as a standard uncertainty of each, in its interval")
    return FlightResult(segs, f, f.params, tuple(fix), times, seg, notes, margin)


KEPT = {"mass": "weighed: the specific force fixes the force-side parameters relative to it",
        "Jpx": "the propellers' inertia (gyroscopic and spin-up torques): given",
        "Jpn": "the propellers' inertia: given"}
GEOMETRY = ("rho", "chord", "span", "wing_area", "dry_area", "prop_radius", "p1_x", "p1_y", "p1_z", "p2_x", "p2_y",
            "p2_z", "a1_x", "a1_y", "a1_z", "a2_x", "a2_y", "a2_z")


def report(res: FlightResult, given: str) -> str:
    from . import report as rp

    lines = ["tailsitter-fmu identify flight: the phi parameters, the damping and the inertias from flight data",
             "flights: " + "; ".join(f"{s.source}: {int(np.count_nonzero(s.valid))} of {s.n} samples at "
                                     f"{1.0 / s.h:.4g} Hz, t = {s.time[s.valid][0]:g} to {s.time[s.valid][-1]:g} s"
                                     for s in res.samples),
             f"given values (start of the estimated parameters, value of the others): {given}",
             "method: equation error on the specific force and the angular acceleration (Eq. 99) with the model's "
             "wrench (docs/identification.md), the same filter on both sides, per-component weights from the "
             "residuals, Phi and J kept positive definite",
             ""]
    lines += rp.common(res.fit, res.params, res.margin) + [""]
    lines += rp.ratios(res.fit) + [""]
    lines += rp.kept(res.fit, res.params, {k: v for k, v in KEPT.items()}, res.fixed, GEOMETRY)
    lines += ["", "Notes:"] + [f"  {n}" for n in res.notes]
    return "\n".join(lines) + "\n"


def figure(res: FlightResult, path: str | Path) -> dict[str, tuple[int, int, int, int]]:
    """Measured against fitted specific force and angular acceleration over time, with the residuals."""
    from .plots import write_fit_png

    t = res.times.copy()
    for k in range(1, len(res.samples)):        # flights one after the other on the time axis
        t[res.segment == k] += t[res.segment == k - 1].max() - t[res.segment == k].min() + res.samples[k].h
    f = res.fit
    return write_fit_png(path, t, "time (s)" + (", flights end to end" if len(res.samples) > 1 else ""),
                         COMPONENTS, f.fitted + f.residuals, f.fitted, "flight: measured and fitted (filtered)",
                         lines=True)
