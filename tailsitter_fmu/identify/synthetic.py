"""Wind-tunnel measurements made through the FMU itself: the wrench outputs ``F_x .. M_z`` of the
TailSitter FMU held at rest in a wind (its ``wind_*`` inputs give the air velocity), for campaign
conditions.  The tests' synthetic campaigns and the example file come from here, so the
identification is checked against the FMU, not against its own Python regressors.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..simulation import Instance, Unpacked, unpack
from .campaign import CONDITIONS, WRENCH, air_velocity
from .flight_data import rotation


def fmu_wrench(fmu: str | Path | Unpacked, params: Mapping[str, float], conditions: np.ndarray) -> np.ndarray:
    """(N, 6) F_x..M_z of the FMU (a path or a ``simulation.Unpacked``) with ``params`` (FMU variable
    names) at rest, for conditions (N, 7) in the order of ``campaign.CONDITIONS``."""
    owns = not isinstance(fmu, Unpacked)
    u = unpack(fmu) if owns else fmu
    inst = Instance(u, params=dict(params), name="windtunnel")
    try:
        R = rotation(inst.get(["quat_w", "quat_x", "quat_y", "quat_z"])[None, :])[0]
        cond = np.asarray(conditions, dtype=float)
        wind = -air_velocity(cond) @ R.T            # at rest: v_a = -D wind, so wind (NED) = -R v_a
        out = np.empty((cond.shape[0], 6))
        for k in range(cond.shape[0]):
            inst.set(omega1=cond[k, 3], omega2=cond[k, 4], delta1=cond[k, 5], delta2=cond[k, 6],
                     wind_n=wind[k, 0], wind_e=wind[k, 1], wind_d=wind[k, 2])
            out[k] = inst.get(WRENCH)
        return out
    finally:
        inst.close()
        if owns:
            u.close()


def standard_conditions(airspeeds=(0.0, 4.0, 8.0, 12.0), alphas_deg=tuple(range(-10, 91, 10)),
                        betas_deg=(-10.0, 0.0, 10.0), omegas=(350.0, 600.0), deltas=(-0.3, 0.0, 0.3),
                        differential: float = 0.15) -> np.ndarray:
    """A campaign that determines every wind-tunnel parameter (campaign.CONDITIONS order):

    * at each airspeed (0: static thrust), alpha and propeller speed, the elevons at each deflection
      together, at zero sideslip, the propellers counter-rotating (omega1 = -omega2);
    * at each airspeed > 0 and alpha, each non-zero sideslip with the elevons neutral;
    * differential propeller speeds (|omega1| = (1 - differential) |omega2|: the reaction torques
      do not cancel, km) and differential elevons (+-delta), at every airspeed and every second alpha.
    """
    rows = []
    for V in airspeeds:
        als = alphas_deg if V > 0 else (0.0,)
        for al in als:
            for w in omegas:
                for d in deltas:
                    rows.append((V, al, 0.0, -w, w, d, d))
            if V > 0:
                for be in betas_deg:
                    if be != 0.0:
                        rows.append((V, al, be, -omegas[-1], omegas[-1], 0.0, 0.0))
        for al in als[::2]:
            w = omegas[-1]
            rows.append((V, al, 0.0, -(1.0 - differential) * w, w, deltas[-1], deltas[0]))
            rows.append((V, al, 0.0, -w, (1.0 - differential) * w, deltas[0], deltas[-1]))
    out = np.array(rows, dtype=float)
    assert out.shape[1] == len(CONDITIONS)
    return out


def noisy(wrench: np.ndarray, sigma_force: float, sigma_moment: float, seed: int) -> np.ndarray:
    """``wrench`` plus independent Gaussian noise of the given standard deviations (N, N.m)."""
    rng = np.random.default_rng(seed)
    s = np.array([sigma_force] * 3 + [sigma_moment] * 3)
    return wrench + rng.standard_normal(wrench.shape) * s


def noisy_load(wrench: np.ndarray, floor: np.ndarray | float, share: float, seed: int) -> np.ndarray:
    """``wrench`` plus independent Gaussian noise whose variance grows with the load, as a strain-gauge
    balance's: sigma^2 = floor^2 + (share |load|)^2 per value (``floor`` (6,) or a scalar, in N and N.m;
    ``share`` a fraction of the load); share 0 is constant noise, floor 0 load-proportional noise."""
    rng = np.random.default_rng(seed)
    a = np.broadcast_to(np.asarray(floor, dtype=float), (wrench.shape[1],))
    sd = np.sqrt(a[None, :] ** 2 + (share * np.abs(wrench)) ** 2)
    return wrench + rng.standard_normal(wrench.shape) * sd


def write_example(path: str | Path, fmu: str | Path | Unpacked, params: Mapping[str, float], seed: int = 20,
                  sigma_force: float = 0.01, sigma_moment: float = 5e-4, header: str = "") -> None:
    """An example campaign file: ``standard_conditions`` through the FMU with ``params``, plus noise."""
    from ..files import atomic_open
    from .campaign import write_csv

    cond = standard_conditions()
    w = noisy(fmu_wrench(fmu, params, cond), sigma_force, sigma_moment, seed)
    with atomic_open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(write_csv(cond, w, header))
