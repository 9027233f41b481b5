"""The mixer of the ArduPilot SITL bridge: ArduPlane's servo outputs (PWM, us) to the FMU's inputs
``omega1 omega2 delta1 delta2``.

A twin-motor tailsitter with elevons drives four outputs (SERVOn_FUNCTION 73 throttle left, 74
throttle right, 77 elevon left, 78 elevon right).  The mixer file (TOML, docs/sitl.md) says which
output is which and how its PWM becomes a propeller speed or a deflection::

    [omega1]                # left propeller
    servo = 1               # SERVO1 (1-based)
    pwm_min = 1000          # us: stopped at and below it
    pwm_max = 2000          # us: omega_at_max at and above it
    omega_at_max = 850.0    # rad/s
    direction = -1          # the sign of omega about b1 (the MAVion's left propeller: omega1 < 0)

    [delta1]                # left elevon
    servo = 3
    pwm_trim = 1500         # us: no deflection
    pwm_range = 500         # us from the trim to full deflection
    deflection = 0.5        # rad at full deflection
    sign = -1               # +1: PWM above the trim is trailing edge down (the model's positive delta)

and ``accept = [800, 2200]`` (top level, or per output): a PWM outside it is refused, naming the
output.  Each input is linear in the PWM, clamped at its end points:
``value = gain (pwm - zero)`` clamped to ``[lo, hi]`` (:class:`Channel`), which is what the C bridge
applies per packet and :meth:`Mixer.inputs` applies to a log's PWM samples.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..files import read_text

INPUTS = ("omega1", "omega2", "delta1", "delta2")
MAX_SERVO = 32
DEFAULT_ACCEPT = (800.0, 2200.0)
OMEGA_AT_MAX_LIMIT = 10000.0      # rad/s: beyond any propeller a tail sitter carries
DEFLECTION_LIMIT = math.pi / 2.0  # rad: an elevon at full deflection, at most square to the wing
THROTTLE_KEYS = {"servo", "pwm_min", "pwm_max", "omega_at_max", "direction", "accept"}
ELEVON_KEYS = {"servo", "pwm_trim", "pwm_range", "deflection", "sign", "accept"}


class MixerError(ValueError):
    """A mixer file or a PWM value the bridge cannot use; the message names it."""


@dataclass(frozen=True)
class Channel:
    """One model input from one servo output: ``clamp(gain (pwm - zero), lo, hi)``, PWM accepted in
    ``[accept_lo, accept_hi]``."""

    name: str
    servo: int           # 1-based SERVOn
    zero: float
    gain: float
    lo: float
    hi: float
    accept_lo: float
    accept_hi: float

    def value(self, pwm: np.ndarray | float) -> np.ndarray:
        return np.clip(self.gain * (np.asarray(pwm, dtype=float) - self.zero), self.lo, self.hi)


@dataclass(frozen=True)
class Mixer:
    channels: tuple[Channel, Channel, Channel, Channel]   # omega1 omega2 delta1 delta2
    source: str = "<built-in>"

    def inputs(self, pwm: np.ndarray) -> np.ndarray:
        """(n, 4) omega1 omega2 delta1 delta2 from (n, k) PWM samples of servo outputs 1..k
        (vectorised; a PWM outside a channel's accepted range raises MixerError)."""
        a = np.atleast_2d(np.asarray(pwm, dtype=float))
        out = np.empty((a.shape[0], 4))
        for i, c in enumerate(self.channels):
            if c.servo > a.shape[1]:
                raise MixerError(f"{self.source}: {c.name} reads SERVO{c.servo}, the samples carry {a.shape[1]} outputs")
            x = a[:, c.servo - 1]
            bad = ~((x >= c.accept_lo) & (x <= c.accept_hi))
            if bad.any():
                k = int(np.argmax(bad))
                raise MixerError(f"SERVO{c.servo} ({c.name}) = {x[k]:g} us in sample {k} is outside the accepted "
                                 f"range {c.accept_lo:g}..{c.accept_hi:g} us")
            out[:, i] = c.value(x)
        return out


def _number(src: str, key: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise MixerError(f"{src}: {key} = {v!r} is not a finite number")
    return float(v)


def _accept(src: str, name: str, v: object) -> tuple[float, float]:
    if not (isinstance(v, list) and len(v) == 2):
        raise MixerError(f"{src}: [{name}] accept = {v!r} must be [lowest, highest] in us")
    lo, hi = (_number(src, f"[{name}] accept", x) for x in v)
    if not 0.0 <= lo < hi <= 65535.0:
        raise MixerError(f"{src}: [{name}] accept = [{lo:g}, {hi:g}] must satisfy 0 <= lowest < highest <= 65535")
    return lo, hi


def _servo(src: str, name: str, v: object) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_SERVO:
        raise MixerError(f"{src}: [{name}] servo = {v!r} must be a servo output number 1..{MAX_SERVO}")
    return v


def _sign(src: str, name: str, key: str, v: object) -> float:
    if v not in (1, -1) or isinstance(v, bool):
        raise MixerError(f"{src}: [{name}] {key} = {v!r} must be 1 or -1")
    return float(v)


def _channel(src: str, name: str, t: object, accept: tuple[float, float]) -> Channel:
    if not isinstance(t, dict):
        raise MixerError(f"{src}: [{name}] must be a table")
    throttle = name.startswith("omega")
    keys = THROTTLE_KEYS if throttle else ELEVON_KEYS
    unknown = sorted(set(t) - keys)
    if unknown:
        raise MixerError(f"{src}: [{name}] has unknown key {unknown[0]!r} (known: {', '.join(sorted(keys))})")
    missing = sorted(keys - {"accept"} - set(t))
    if missing:
        raise MixerError(f"{src}: [{name}] lacks {missing[0]!r}")
    servo = _servo(src, name, t["servo"])
    lo_ok, hi_ok = _accept(src, name, t["accept"]) if "accept" in t else accept
    if throttle:
        p0, p1 = _number(src, f"[{name}] pwm_min", t["pwm_min"]), _number(src, f"[{name}] pwm_max", t["pwm_max"])
        w = _number(src, f"[{name}] omega_at_max", t["omega_at_max"])
        d = _sign(src, name, "direction", t["direction"])
        if not p1 > p0:
            raise MixerError(f"{src}: [{name}] pwm_max = {p1:g} must be above pwm_min = {p0:g}")
        if not 0.0 < w <= OMEGA_AT_MAX_LIMIT:
            raise MixerError(f"{src}: [{name}] omega_at_max = {w:g} rad/s must be > 0 and at most "
                             f"{OMEGA_AT_MAX_LIMIT:g} rad/s (about 95,000 rpm)")
        ends = sorted((0.0, d * w))
        return Channel(name, servo, p0, d * w / (p1 - p0), ends[0], ends[1], lo_ok, hi_ok)
    trim, rng = _number(src, f"[{name}] pwm_trim", t["pwm_trim"]), _number(src, f"[{name}] pwm_range", t["pwm_range"])
    defl = _number(src, f"[{name}] deflection", t["deflection"])
    s = _sign(src, name, "sign", t["sign"])
    if not rng > 0.0:
        raise MixerError(f"{src}: [{name}] pwm_range = {rng:g} us must be > 0")
    if not 0.0 < defl <= DEFLECTION_LIMIT:
        raise MixerError(f"{src}: [{name}] deflection = {defl:g} rad must be > 0 and at most pi/2 (90 deg)")
    return Channel(name, servo, trim, s * defl / rng, -defl, defl, lo_ok, hi_ok)


def parse_mixer(data: dict, source: str = "<mixer>") -> Mixer:
    """The mixer of a parsed TOML table (MixerError naming what is wrong)."""
    unknown = sorted(set(data) - set(INPUTS) - {"accept"})
    if unknown:
        raise MixerError(f"{source}: unknown output {unknown[0]!r} (the model's inputs are {', '.join(INPUTS)}; "
                         "and accept = [lo, hi])")
    missing = [n for n in INPUTS if n not in data]
    if missing:
        raise MixerError(f"{source}: no [{missing[0]}] table (the mixer needs {', '.join(INPUTS)})")
    accept = _accept(source, "top level", data["accept"]) if "accept" in data else DEFAULT_ACCEPT
    chans = tuple(_channel(source, n, data[n], accept) for n in INPUTS)
    servos = [c.servo for c in chans]
    for i, s in enumerate(servos):
        if servos.index(s) != i:
            raise MixerError(f"{source}: {INPUTS[servos.index(s)]} and {INPUTS[i]} both read SERVO{s}")
    return Mixer(chans, source)  # type: ignore[arg-type]


# --- PX4: HIL_ACTUATOR_CONTROLS' normalised outputs ------------------------------------------------------
PX4_OUTPUTS = 16                  # HIL_ACTUATOR_CONTROLS.controls
PX4_TOLERANCE = 1e-6              # beyond [0, 1] (motors) and [-1, 1] (servos): refused
PX4_MOTOR_KEYS = {"output", "omega_at_max", "direction"}
PX4_SERVO_KEYS = {"output", "deflection", "sign"}


def _px4_channel(src: str, name: str, t: object) -> Channel:
    if not isinstance(t, dict):
        raise MixerError(f"{src}: [{name}] must be a table")
    throttle = name.startswith("omega")
    keys = PX4_MOTOR_KEYS if throttle else PX4_SERVO_KEYS
    unknown = sorted(set(t) - keys)
    if unknown:
        raise MixerError(f"{src}: [{name}] has unknown key {unknown[0]!r} (known: {', '.join(sorted(keys))})")
    missing = sorted(keys - set(t))
    if missing:
        raise MixerError(f"{src}: [{name}] lacks {missing[0]!r}")
    out = t["output"]
    if isinstance(out, bool) or not isinstance(out, int) or not 1 <= out <= PX4_OUTPUTS:
        raise MixerError(f"{src}: [{name}] output = {out!r} must be a PX4 output 1..{PX4_OUTPUTS} (PWM_MAIN_FUNCn: "
                         "HIL_ACTUATOR_CONTROLS controls[n - 1])")
    if throttle:
        w = _number(src, f"[{name}] omega_at_max", t["omega_at_max"])
        d = _sign(src, name, "direction", t["direction"])
        if not 0.0 < w <= OMEGA_AT_MAX_LIMIT:
            raise MixerError(f"{src}: [{name}] omega_at_max = {w:g} rad/s must be > 0 and at most "
                             f"{OMEGA_AT_MAX_LIMIT:g} rad/s (about 95,000 rpm)")
        ends = sorted((0.0, d * w))
        return Channel(name, out, 0.0, d * w, ends[0], ends[1], -PX4_TOLERANCE, 1.0 + PX4_TOLERANCE)
    defl = _number(src, f"[{name}] deflection", t["deflection"])
    s = _sign(src, name, "sign", t["sign"])
    if not 0.0 < defl <= DEFLECTION_LIMIT:
        raise MixerError(f"{src}: [{name}] deflection = {defl:g} rad must be > 0 and at most pi/2 (90 deg)")
    return Channel(name, out, 0.0, s * defl, -defl, defl, -1.0 - PX4_TOLERANCE, 1.0 + PX4_TOLERANCE)


def parse_px4_mixer(data: dict, source: str = "<mixer>") -> Mixer:
    """The PX4 bridge's mixer of a parsed TOML table: each model input from one of PX4's outputs
    (``output = n``: HIL_ACTUATOR_CONTROLS controls[n - 1], PWM_MAIN_FUNCn), a motor's 0..1 linear to
    ``direction * omega_at_max``, a servo's -1..1 linear to ``sign * deflection`` (MixerError naming what is
    wrong)."""
    unknown = sorted(set(data) - set(INPUTS))
    if unknown:
        raise MixerError(f"{source}: unknown output {unknown[0]!r} (the model's inputs are {', '.join(INPUTS)})")
    missing = [n for n in INPUTS if n not in data]
    if missing:
        raise MixerError(f"{source}: no [{missing[0]}] table (the mixer needs {', '.join(INPUTS)})")
    chans = tuple(_px4_channel(source, n, data[n]) for n in INPUTS)
    outs = [c.servo for c in chans]
    for i, o in enumerate(outs):
        if outs.index(o) != i:
            raise MixerError(f"{source}: {INPUTS[outs.index(o)]} and {INPUTS[i]} both read output {o}")
    return Mixer(chans, source)  # type: ignore[arg-type]


PX4_DEFAULT = "mavion-px4-mixer.toml"


def load_px4_mixer(path: str | Path | None = None) -> Mixer:
    """The PX4 mixer of a TOML file, or the MAVion's (``None``: data/mavion-px4-mixer.toml)."""
    if path is None:
        text = resources.files(__package__).joinpath("data", PX4_DEFAULT).read_text(encoding="utf-8")
        return parse_px4_mixer(tomllib.loads(text), "<built-in MAVion PX4 mixer>")
    p = Path(path)
    text = read_text(p, "mixer file", MixerError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise MixerError(f"mixer file {str(p)!r} is malformed: {e}") from None
    return parse_px4_mixer(data, str(p))


def default_mixer_text() -> str:
    """The MAVion's mixer file (tailsitter_fmu/sitl/data/mavion-mixer.toml)."""
    return resources.files(__package__).joinpath("data", "mavion-mixer.toml").read_text(encoding="utf-8")


def load_mixer(path: str | Path | None = None) -> Mixer:
    """The mixer of a TOML file, or the MAVion's (``None``)."""
    if path is None:
        return parse_mixer(tomllib.loads(default_mixer_text()), "<built-in MAVion mixer>")
    p = Path(path)
    text = read_text(p, "mixer file", MixerError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise MixerError(f"mixer file {str(p)!r} is malformed: {e}") from None
    return parse_mixer(data, str(p))
