"""The sensors the PX4 bridge simulates (PX4 expects its simulator to give it an IMU, a magnetometer, a
barometer, a pitot and a GPS; ArduPilot simulates its own from the state the JSON bridge sends): their
rates and noise, the ``[sensors]`` table of a SITL settings file (docs/sitl-px4.md).

The defaults follow what PX4's own Gazebo simulation gives a PX4 SITL user (PX4-SITL_gazebo-classic's IMU
plugin: gyro 8.7e-4 rad/s/sqrt(Hz), accelerometer 6.4e-3 m/s^2/sqrt(Hz), i.e. 0.0138 rad/s and 0.10 m/s^2
per sample at 250 Hz; barometer and airspeed 1 Pa), a magnetometer of 5 mgauss, and a GPS whose position
wanders by a first-order Gauss-Markov process (0.3 m, 0.5 m; 60 s) plus a few centimetres of white noise,
reported with eph 0.5 m, epv 0.8 m, at 10 Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from ..flight.settings import ScenarioError


@dataclass(frozen=True)
class Sensors:
    """Rates (Hz): one HIL_SENSOR per frame (PX4 answers at its IMU_INTEG_RATE, 250 Hz), HIL_GPS,
    HIL_STATE_QUATERNION (0: none).  Noise: white, per sample (standard deviations); the GPS position
    also wanders.  ``noise = false`` sets every deviation to 0 (the values then carry a dither of 1e-6
    of their scale: PX4 takes a value repeated exactly 100 times for a stuck sensor).  ``mag_year``: the
    date of the geomagnetic field (WMM2025, 2025.0 to 2030.0)."""

    rate: float = 250.0
    gps_rate: float = 10.0
    state_rate: float = 50.0
    noise: bool = True
    seed: float = 0
    accel: float = 0.1            # m/s^2
    gyro: float = 0.0138          # rad/s
    mag: float = 0.005            # gauss
    baro: float = 1.0             # Pa
    dpres: float = 1.0            # Pa
    gps_h: float = 0.05           # m, white
    gps_v: float = 0.08           # m
    gps_vel: float = 0.05         # m/s
    gps_bias_h: float = 0.3       # m: the wander's stationary deviation
    gps_bias_v: float = 0.5       # m
    gps_bias_tau: float = 60.0    # s
    eph: float = 0.5              # m: what HIL_GPS reports
    epv: float = 0.8              # m
    mag_year: float = 2026.0

    def quiet(self) -> "Sensors":
        return replace(self, noise=False)


LIMITS = {"rate": (50.0, 1000.0), "gps_rate": (1.0, 50.0), "state_rate": (0.0, 1000.0), "accel": (0.0, 10.0),
          "gyro": (0.0, 1.0), "mag": (0.0, 0.5), "baro": (0.0, 1000.0), "dpres": (0.0, 100.0), "gps_h": (0.0, 10.0),
          "gps_v": (0.0, 10.0), "gps_vel": (0.0, 5.0), "gps_bias_h": (0.0, 20.0), "gps_bias_v": (0.0, 20.0),
          "gps_bias_tau": (0.1, 3600.0), "eph": (0.01, 100.0), "epv": (0.01, 100.0), "mag_year": (2025.0, 2030.0),
          "seed": (0.0, 2.0 ** 53)}


def check(s: Sensors, source: str = "<settings>") -> Sensors:
    """``s`` if every number is within reason (ScenarioError naming the key otherwise)."""
    for f in fields(s):
        if f.name == "noise":
            continue
        v = getattr(s, f.name)
        lo, hi = LIMITS[f.name]
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ScenarioError(f"{source}: [sensors] {f.name} = {v:g} must be within {lo:g} to {hi:g}")
    if s.seed != int(s.seed):
        raise ScenarioError(f"{source}: [sensors] seed = {s.seed:g} must be a whole number")
    if s.gps_rate > s.rate or (s.state_rate > s.rate):
        raise ScenarioError(f"{source}: [sensors] gps_rate and state_rate must not exceed rate ({s.rate:g} Hz)")
    return s
