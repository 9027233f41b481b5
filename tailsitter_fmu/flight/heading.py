"""The heading law of the controller: weathervaning (belly into the wind) in hover and slow flight,
blended into the planned flight-path heading as the planned ground speed grows.

A tail sitter in hover can only lean into the wind on its belly side (b3): with the wind from
behind it would have to fly backwards, on the side of the wing it was not trimmed for.  So in hover
and at low speed the controller turns the belly into the wind, and at cruise it flies the planned
heading (the flight path).  The law is a deterministic function of the controller's state and of
its inputs (the reference velocity and heading, the controller's wind estimate, the step), in
scalar arithmetic that ports line by line to C:

1. **Wind filter**: the wind estimate is low-passed, ``w_f += dt / (wind_filter + dt) (w - w_f)``
   (horizontal components; starts at the first estimate), so that the heading does not chase
   turbulence.
2. **Air direction**: ``a = v_ref - w_f`` (horizontal) is where the vehicle must move relative to
   the air; its azimuth ``psi_air`` is the heading that puts the belly into the wind.
3. **Hysteresis on the air speed**: the law engages when ``|a| >= engage_speed`` and releases
   below ``release_speed`` (< engage_speed); released, the target heading is held, so light or
   calm air never makes it hunt.
4. **Dead band on the direction**: engaged, the target heading jumps to ``psi_air`` only when
   ``psi_air`` is more than ``dead_band_deg`` away from it; otherwise the target is held.  With the
   plan's ``vane_offset`` (rad, 0 by default: then this is skipped) ``psi_air`` is first replaced by the
   nearer (to the target) of ``psi_air + vane_offset`` and ``psi_air - vane_offset``: pi/2 puts a wing
   tip into the wind, the mission near the ground (docs/control.md).
5. **Blend**: ``s = 1`` up to ``blend_start`` of planned ground speed, ``0`` from ``blend_end``
   (1-cosine in between); the commanded offset from the planned heading is
   ``o_t = s wrap(target - yaw_ref)``.  At cruise (``s = 0``) the heading is the plan's.
6. **Rate and acceleration limits**: the offset ``o`` follows ``o_t`` with
   ``r_cmd = clip(wrap(o_t - o) / time_constant, +-max_rate)``,
   ``r += clip(r_cmd - r, +-max_accel dt)``, ``o += r dt``; a settled zero offset is set exactly
   to zero (the planned heading, bit for bit).

Output: the heading ``yaw_ref + o`` and its rate ``yaw_rate_ref + r``, which the controller uses
in place of the plan's (attitude reference, heading axes of the position error, rate reference).
With ``weathervane = False`` the plan's heading and rate pass through unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from collections.abc import Sequence


class HeadingLawError(ValueError):
    """A heading-law setting out of its range; ``key`` names it."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


@dataclass(frozen=True)
class HeadingLaw:
    """The weathervane law's settings (the [controller] table of a scenario file)."""

    weathervane: bool = True
    engage_speed: float = 1.0  # m/s of horizontal air speed of the reference: turn into the wind above
    release_speed: float = 0.5  # m/s: hold the heading below (hysteresis)
    dead_band_deg: float = 10.0  # deg: re-aim only when the air comes from further off the target
    max_rate_deg: float = 60.0  # deg/s
    max_accel_deg: float = 120.0  # deg/s^2
    time_constant: float = 0.5  # s, of the approach to the target
    wind_filter: float = 0.5  # s, low-pass of the wind estimate
    blend_start: float = 2.0  # m/s of planned ground speed: full weathervane below
    blend_end: float = 5.0  # m/s: the planned heading from here on

    def check(self) -> "HeadingLaw":
        if not isinstance(self.weathervane, bool):
            raise HeadingLawError("weathervane", f"weathervane = {self.weathervane!r} must be true or false")
        for f in fields(self):
            if f.name == "weathervane":
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise HeadingLawError(f.name, f"{f.name} = {v!r} is not a finite number")
        positive = ("engage_speed", "max_rate_deg", "max_accel_deg", "time_constant")
        for k in positive:
            if not getattr(self, k) > 0:
                raise HeadingLawError(k, f"{k} = {getattr(self, k):g} must be > 0")
        for k in ("release_speed", "wind_filter", "blend_start", "dead_band_deg"):
            if getattr(self, k) < 0:
                raise HeadingLawError(k, f"{k} = {getattr(self, k):g} must be >= 0")
        if not self.release_speed < self.engage_speed:
            raise HeadingLawError("release_speed", f"release_speed = {self.release_speed:g} m/s must be below "
                                  f"engage_speed = {self.engage_speed:g} m/s (the hysteresis)")
        if not self.dead_band_deg < 90.0:
            raise HeadingLawError("dead_band_deg", f"dead_band_deg = {self.dead_band_deg:g} must be below 90 deg")
        if not self.blend_start < self.blend_end:
            raise HeadingLawError("blend_end", f"blend_end = {self.blend_end:g} m/s must be above blend_start = "
                                  f"{self.blend_start:g} m/s")
        if self.max_accel_deg * self.time_constant < self.max_rate_deg:
            raise HeadingLawError("max_accel_deg", f"max_accel_deg = {self.max_accel_deg:g} is below max_rate_deg / "
                                  f"time_constant = {self.max_rate_deg / self.time_constant:g}: the heading would "
                                  "overshoot its target")
        return self


def wrap(a: float) -> float:
    """The angle ``a`` in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def blend(ground_speed: float, law: HeadingLaw) -> float:
    """1 (weathervane) up to blend_start, 0 (planned heading) from blend_end, 1-cosine between."""
    x = (ground_speed - law.blend_start) / (law.blend_end - law.blend_start)
    if x <= 0.0:
        return 1.0
    if x >= 1.0:
        return 0.0
    return 0.5 * (1.0 + math.cos(math.pi * x))


class Weathervane:
    """The heading law with its state (filtered wind, target, engaged flag, offset and its rate)."""

    def __init__(self, law: HeadingLaw | None = None):
        self.law = (law or HeadingLaw()).check()
        self.reset()

    def reset(self) -> None:
        self.wind_n = self.wind_e = 0.0
        self.started = False
        self.target = 0.0
        self.engaged = False
        self.offset = 0.0
        self.rate = 0.0

    def __call__(self, vel_ref: Sequence[float], yaw_ref: float, yaw_rate_ref: float, wind: Sequence[float],
                 dt: float, vane_offset: float = 0.0) -> tuple[float, float]:
        """(heading, heading rate) to fly now, from the planned velocity (NED), heading and rate, and
        the controller's wind estimate (NED); advances the state by ``dt``.  ``vane_offset`` (rad, from
        the plan; 0 = belly into the wind) is added to the air direction: pi/2 puts the left wing tip
        into the wind (the mission near the ground)."""
        law = self.law
        if not law.weathervane:
            return yaw_ref, yaw_rate_ref
        wn, we = float(wind[0]), float(wind[1])
        if not self.started:
            self.wind_n, self.wind_e, self.target, self.started = wn, we, float(yaw_ref), True
        else:
            k = dt / (law.wind_filter + dt)
            self.wind_n += k * (wn - self.wind_n)
            self.wind_e += k * (we - self.wind_e)
        an, ae = float(vel_ref[0]) - self.wind_n, float(vel_ref[1]) - self.wind_e
        air = math.hypot(an, ae)
        self.engaged = air >= (law.release_speed if self.engaged else law.engage_speed)
        if self.engaged:
            psi_air = math.atan2(ae, an)
            if vane_offset:   # the nearer of the two: left or right wing tip into the wind
                a1, a2 = psi_air + vane_offset, psi_air - vane_offset
                psi_air = a1 if abs(wrap(a1 - self.target)) <= abs(wrap(a2 - self.target)) else a2
            if abs(wrap(psi_air - self.target)) > math.radians(law.dead_band_deg):
                self.target = psi_air
        s = blend(math.hypot(float(vel_ref[0]), float(vel_ref[1])), law)
        goal = s * wrap(self.target - yaw_ref)
        r_max, a_max = math.radians(law.max_rate_deg), math.radians(law.max_accel_deg)
        r_cmd = min(max(wrap(goal - self.offset) / law.time_constant, -r_max), r_max)
        self.rate += min(max(r_cmd - self.rate, -a_max * dt), a_max * dt)
        self.offset += self.rate * dt
        if goal == 0.0 and abs(self.offset) < 1e-9 and abs(self.rate) < 1e-9:
            self.offset = self.rate = 0.0
        return yaw_ref + self.offset, yaw_rate_ref + self.rate

    def run(self, vel_ref: Sequence[Sequence[float]], yaw_ref: Sequence[float], yaw_rate_ref: Sequence[float],
            wind: Sequence[Sequence[float]], dt: float, vane_offset: Sequence[float] | None = None,
            cut: Sequence[bool] | None = None) -> list[float]:
        """The headings of ``__call__`` over a whole sequence (one call per sample, with the sample's
        ``vane_offset``), from the current state: the same arithmetic in one loop (bitwise the same
        results, a few times faster).  Where ``cut`` is true (motors off: the controller is not called)
        the planned heading is returned and the state does not move."""
        law = self.law
        if not law.weathervane:
            return [float(y) for y in yaw_ref]
        tau, rel, eng, band = law.wind_filter, law.release_speed, law.engage_speed, math.radians(law.dead_band_deg)
        b0, b1, tc = law.blend_start, law.blend_end, law.time_constant
        r_max, a_max = math.radians(law.max_rate_deg), math.radians(law.max_accel_deg)
        wn_f, we_f, started, target, engaged = self.wind_n, self.wind_e, self.started, self.target, self.engaged
        offset, rate = self.offset, self.rate
        pi, tau2, hypot, atan2, cos = math.pi, 2.0 * math.pi, math.hypot, math.atan2, math.cos
        out = []
        n = len(yaw_ref)
        offs = [0.0] * n if vane_offset is None else vane_offset
        cuts = [False] * n if cut is None else cut
        for v, y, w, vo, off in zip(vel_ref, yaw_ref, wind, offs, cuts):
            if off:
                out.append(float(y))
                continue
            wn, we = float(w[0]), float(w[1])
            if not started:
                wn_f, we_f, target, started = wn, we, float(y), True
            else:
                k = dt / (tau + dt)
                wn_f += k * (wn - wn_f)
                we_f += k * (we - we_f)
            vn, ve = float(v[0]), float(v[1])
            an, ae = vn - wn_f, ve - we_f
            engaged = hypot(an, ae) >= (rel if engaged else eng)
            if engaged:
                psi_air = atan2(ae, an)
                if vo:   # the nearer of the two (step 4): left or right wing tip into the wind
                    a1, a2 = psi_air + vo, psi_air - vo
                    psi_air = a1 if abs((a1 - target + pi) % tau2 - pi) <= abs((a2 - target + pi) % tau2 - pi) else a2
                if abs((psi_air - target + pi) % tau2 - pi) > band:
                    target = psi_air
            x = (hypot(vn, ve) - b0) / (b1 - b0)
            s = 1.0 if x <= 0.0 else (0.0 if x >= 1.0 else 0.5 * (1.0 + cos(pi * x)))
            goal = s * ((target - y + pi) % tau2 - pi)
            r_cmd = min(max(((goal - offset + pi) % tau2 - pi) / tc, -r_max), r_max)
            rate += min(max(r_cmd - rate, -a_max * dt), a_max * dt)
            offset += rate * dt
            if goal == 0.0 and abs(offset) < 1e-9 and abs(rate) < 1e-9:
                offset = rate = 0.0
            out.append(y + offset)
        self.wind_n, self.wind_e, self.started, self.target, self.engaged = wn_f, we_f, started, target, engaged
        self.offset, self.rate = offset, rate
        return out
