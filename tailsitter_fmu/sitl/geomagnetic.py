"""The Earth's magnetic field at the SITL home: the World Magnetic Model WMM2025 (NOAA NCEI and the
British Geological Survey; public domain), the field model PX4's own tables come from, so that the
magnetometer the PX4 bridge sends agrees with the declination and inclination PX4's estimator expects.

``data/WMM2025.COF`` is NCEI's coefficient file as distributed (WMM2025COF.zip; sha256
dfa85978...b075582f): degree and order 12, epoch 2025.0, valid to 2030.0.  The synthesis follows the
WMM2025 technical report, section 1.2: geodetic to geocentric coordinates (WGS 84), the Gauss coefficients
at the date (linear secular variation), the field from Schmidt semi-normalised associated Legendre
functions at the reference radius 6371.2 km, rotated back to the geodetic north, east, down frame.
tests/test_sitl_px4_sensors.py checks it against NCEI's published test values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

COF = Path(__file__).resolve().parent / "data" / "WMM2025.COF"
A_WGS84 = 6378.137              # km
F_WGS84 = 1.0 / 298.257223563
E2 = F_WGS84 * (2.0 - F_WGS84)
R_REF = 6371.2                  # km: the geomagnetic reference radius
VALID_YEARS = 5.0


@dataclass(frozen=True)
class Model:
    epoch: float
    n_max: int
    g: np.ndarray          # [n, m], nT
    h: np.ndarray
    g_dot: np.ndarray      # nT / year
    h_dot: np.ndarray


@lru_cache(maxsize=1)
def wmm2025() -> Model:
    lines = COF.read_text(encoding="ascii").splitlines()
    epoch = float(lines[0].split()[0])
    rows = [ln.split() for ln in lines[1:] if ln.strip() and not ln.startswith("9999")]
    n_max = max(int(r[0]) for r in rows)
    arrs = [np.zeros((n_max + 1, n_max + 1)) for _ in range(4)]
    for r in rows:
        n, m = int(r[0]), int(r[1])
        for a, v in zip(arrs, r[2:6]):
            a[n, m] = float(v)
    return Model(epoch, n_max, *arrs)


@dataclass(frozen=True)
class Field:
    """The field at a place: north, east, down (gauss), and its declination and inclination (deg)."""

    north: float
    east: float
    down: float

    @property
    def ned(self) -> tuple[float, float, float]:
        return self.north, self.east, self.down

    @property
    def declination(self) -> float:
        return math.degrees(math.atan2(self.east, self.north))

    @property
    def inclination(self) -> float:
        return math.degrees(math.atan2(self.down, math.hypot(self.north, self.east)))

    @property
    def strength(self) -> float:
        return math.sqrt(self.north ** 2 + self.east ** 2 + self.down ** 2)


def _legendre(theta: float, n_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Schmidt semi-normalised P_n^m(cos theta) and their derivatives with respect to theta."""
    c, s = math.cos(theta), math.sin(theta)
    P = np.zeros((n_max + 1, n_max + 1))
    dP = np.zeros_like(P)
    P[0, 0] = 1.0
    for n in range(1, n_max + 1):
        k = 1.0 if n == 1 else math.sqrt((2 * n - 1) / (2 * n))
        P[n, n] = k * s * P[n - 1, n - 1]
        dP[n, n] = k * (c * P[n - 1, n - 1] + s * dP[n - 1, n - 1])
        for m in range(n):
            a = math.sqrt((n - 1) ** 2 - m ** 2) if n - 2 >= m else 0.0
            p2, dp2 = (P[n - 2, m], dP[n - 2, m]) if n - 2 >= m else (0.0, 0.0)
            b = math.sqrt(n * n - m * m)
            P[n, m] = ((2 * n - 1) * c * P[n - 1, m] - a * p2) / b
            dP[n, m] = ((2 * n - 1) * (c * dP[n - 1, m] - s * P[n - 1, m]) - a * dp2) / b
    return P, dP


def field(lat_deg: float, lon_deg: float, alt_m: float, year: float) -> Field:
    """The main field of WMM2025 at a geodetic latitude and longitude (deg), a height above the WGS 84
    ellipsoid (m; mean sea level is near enough for a drone) and a decimal year (within 2025.0 to 2030.0;
    ValueError outside)."""
    model = wmm2025()
    if not (math.isfinite(lat_deg) and -90.0 <= lat_deg <= 90.0 and math.isfinite(lon_deg)):
        raise ValueError(f"latitude {lat_deg:g}, longitude {lon_deg:g} deg are not a position")
    if not (math.isfinite(year) and model.epoch <= year <= model.epoch + VALID_YEARS):
        raise ValueError(f"year {year:g} is outside WMM2025's validity, {model.epoch:g} to "
                         f"{model.epoch + VALID_YEARS:g}")
    if not (math.isfinite(alt_m) and -1e4 <= alt_m <= 1e5):
        raise ValueError(f"altitude {alt_m:g} m is outside -10 km to 100 km")
    phi, lam, h = math.radians(lat_deg), math.radians(lon_deg), alt_m / 1000.0
    rc = A_WGS84 / math.sqrt(1.0 - E2 * math.sin(phi) ** 2)
    p = (rc + h) * math.cos(phi)
    z = (rc * (1.0 - E2) + h) * math.sin(phi)
    r = math.hypot(p, z)
    phi_c = math.asin(z / r)                      # geocentric latitude
    dt = year - model.epoch
    g, hh = model.g + dt * model.g_dot, model.h + dt * model.h_dot
    P, dP = _legendre(math.pi / 2 - phi_c, model.n_max)
    x = y = zz = 0.0
    cos_c = math.cos(phi_c)
    for n in range(1, model.n_max + 1):
        f = (R_REF / r) ** (n + 2)
        for m in range(n + 1):
            cm, sm = math.cos(m * lam), math.sin(m * lam)
            a = g[n, m] * cm + hh[n, m] * sm
            x += f * a * dP[n, m]                                   # north: (1/r) dV/dtheta
            y += f * m * (g[n, m] * sm - hh[n, m] * cm) * P[n, m]   # east (divided by cos phi' below)
            zz -= f * (n + 1) * a * P[n, m]                         # down: dV/dr
    y = y / cos_c if abs(cos_c) > 1e-10 else 0.0
    psi = phi_c - phi
    north = x * math.cos(psi) - zz * math.sin(psi)
    down = x * math.sin(psi) + zz * math.cos(psi)
    return Field(north * 1e-5, y * 1e-5, down * 1e-5)        # nT -> gauss
