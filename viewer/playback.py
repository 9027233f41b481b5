"""Sampling a trajectory at any time, and the wall-clock playback loop."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from .frames import attitude_to_view, ned_to_view, quat_to_matrix, slerp
from .loading import Trajectory
from .vehicle import VehicleState

FloatArray = npt.NDArray[np.float64]
SPEEDS = (0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0)


def _cumtrapz(y: FloatArray, t: FloatArray) -> FloatArray:
    out = np.zeros_like(y)
    if y.size > 1:
        out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))
    return out


class TrajectorySampler:
    """Precomputed viewer-frame arrays of one trajectory; :meth:`state` interpolates at time t."""

    def __init__(self, traj: Trajectory) -> None:
        self.traj = traj
        t = traj.time
        self.time = t
        self.pos_view = ned_to_view(traj.positions_ned())
        q = attitude_to_view(traj.quaternions())
        # remove sign flips so neighbouring samples are on the same hemisphere
        if q.shape[0] > 1:
            dots = np.einsum("ij,ij->i", q[1:], q[:-1])
            flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
            q = q * flips[:, None]
        self.q_view = q
        self.has_inputs = traj.has("omega1", "omega2", "delta1", "delta2")
        z = np.zeros_like(t)
        self.delta1 = traj["delta1"] if traj.has("delta1") else z
        self.delta2 = traj["delta2"] if traj.has("delta2") else z
        self.omega1 = traj["omega1"] if traj.has("omega1") else z
        self.omega2 = traj["omega2"] if traj.has("omega2") else z
        self.angle1 = _cumtrapz(np.nan_to_num(self.omega1), t)
        self.angle2 = _cumtrapz(np.nan_to_num(self.omega2), t)
        wind = np.stack([traj[c] if traj.has(c) else z for c in ("wind_n", "wind_e", "wind_d")], axis=-1)
        self.has_wind = traj.has("wind_n", "wind_e", "wind_d")
        if traj.has("vel_n", "vel_e", "vel_d"):
            vel = np.stack([traj["vel_n"], traj["vel_e"], traj["vel_d"]], axis=-1)
        elif traj.has("u", "v", "w"):
            R = quat_to_matrix(traj.quaternions())
            vel = np.einsum("nij,nj->ni", R, np.stack([traj["u"], traj["v"], traj["w"]], axis=-1))
        elif traj.n > 1:
            vel = np.gradient(traj.positions_ned(), t, axis=0) if np.all(np.diff(t) > 0) else np.zeros((traj.n, 3))
        else:
            vel = np.zeros((traj.n, 3))
        self.rel_wind_view = ned_to_view(wind - vel)
        self.wind_view = ned_to_view(wind)
        self.vel_view = ned_to_view(vel)
        self.has_thrust = traj.has("thrust1", "thrust2")
        self.thrust1 = traj["thrust1"] if self.has_thrust else z
        self.thrust2 = traj["thrust2"] if self.has_thrust else z
        self.has_force = traj.has("F_x", "F_y", "F_z")
        if self.has_force:
            Rv = quat_to_matrix(self.q_view)
            self.force_view = np.einsum("nij,nj->ni", Rv, np.stack([traj["F_x"], traj["F_y"], traj["F_z"]], axis=-1))
        else:
            self.force_view = np.zeros((traj.n, 3))

    def _bracket(self, t: float) -> tuple[int, int, float]:
        tt = self.time
        n = tt.shape[0]
        if n == 1 or t <= tt[0]:
            return 0, 0, 0.0
        if t >= tt[-1]:
            return n - 1, n - 1, 0.0
        j = int(np.searchsorted(tt, t, side="right"))
        i = j - 1
        dt = tt[j] - tt[i]
        s = 0.0 if dt <= 0 else (t - tt[i]) / dt
        return i, j, float(s)

    def state(self, t: float) -> VehicleState:
        i, j, s = self._bracket(t)

        def lerp(a: FloatArray) -> float:
            return float(a[i] + s * (a[j] - a[i]))

        pos = self.pos_view[i] + s * (self.pos_view[j] - self.pos_view[i])
        q = self.q_view[i] if i == j or s == 0.0 else slerp(self.q_view[i], self.q_view[j], s)
        return VehicleState(
            position=pos, wxyz=np.asarray(q),
            delta1=lerp(self.delta1), delta2=lerp(self.delta2),
            prop_angle1=math.fmod(lerp(self.angle1), 2 * math.pi), prop_angle2=math.fmod(lerp(self.angle2), 2 * math.pi),
            omega1=lerp(self.omega1), omega2=lerp(self.omega2),
            rel_wind=self.rel_wind_view[i] + s * (self.rel_wind_view[j] - self.rel_wind_view[i]),
            wind=self.wind_view[i] + s * (self.wind_view[j] - self.wind_view[i]) if self.has_wind else None,
            velocity=self.vel_view[i] + s * (self.vel_view[j] - self.vel_view[i]),
            thrust=(lerp(self.thrust1), lerp(self.thrust2)) if self.has_thrust else None,
            force=self.force_view[i] + s * (self.force_view[j] - self.force_view[i]) if self.has_force else None,
        )


class Playback:
    """Wall-clock playback: time advances by speed x wall time while playing.

    ``on_frame(t)`` is called from the playback thread at up to ``rate`` Hz while playing; the
    callback does the scene update.  Thread-safe setters for time, speed, loop and play state.
    """

    def __init__(self, t0: float, t1: float, on_frame: Callable[[float], None], rate: float = 30.0) -> None:
        self._lock = threading.Lock()
        self.t0, self.t1 = t0, t1
        self._t = t0
        self._wall = time.perf_counter()   # the wall clock (perf_counter) at which time was last advanced
        self.speed = 1.0
        self.loop = True
        self._playing = False
        self._on_frame = on_frame
        self._period = 1.0 / rate
        self._stop = threading.Event()
        self._wake = threading.Event()
        self.frames = 0  # frames delivered while playing (for the frame-rate readout / bench)
        self._thread = threading.Thread(target=self._run, name="viewer-playback", daemon=True)
        self._thread.start()

    @property
    def time(self) -> float:
        return self._t

    @property
    def playing(self) -> bool:
        return self._playing

    def clock(self) -> tuple[float, float]:
        """(time, the wall clock at which playing last advanced it): while playing, time advances by speed
        x the wall time between two of these, whatever the frame rate the machine allows."""
        with self._lock:
            return self._t, self._wall

    def set_range(self, t0: float, t1: float) -> None:
        with self._lock:
            self.t0, self.t1 = t0, t1
            self._t = min(max(self._t, t0), t1)

    def seek(self, t: float) -> None:
        with self._lock:
            self._t = min(max(t, self.t0), self.t1)

    def play(self) -> None:
        with self._lock:
            if self._t >= self.t1 and not self.loop:
                self._t = self.t0
            if self.t1 <= self.t0:
                return
            self._playing = True
        self._wake.set()

    def pause(self) -> None:
        with self._lock:
            self._playing = False

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=2.0)

    def _advance(self, dt_wall: float, now: float | None = None) -> float | None:
        with self._lock:
            if not self._playing:
                return None
            self._wall = time.perf_counter() if now is None else now
            t = self._t + dt_wall * self.speed
            span = self.t1 - self.t0
            if t > self.t1:
                if self.loop and span > 0:
                    t = self.t0 + math.fmod(t - self.t0, span)
                else:
                    t = self.t1
                    self._playing = False
            self._t = t
            return t

    def _run(self) -> None:
        last = time.perf_counter()
        deadline = last
        while not self._stop.is_set():
            if not self._playing:
                self._wake.wait(0.1)
                self._wake.clear()
                last = deadline = time.perf_counter()
                continue
            now = time.perf_counter()
            t = self._advance(now - last, now)
            last = now
            if t is not None:
                try:
                    self._on_frame(t)
                except Exception as e:  # keep the loop alive; the app reports errors
                    print(f"viewer: frame update failed: {e}")
                self.frames += 1
            # fixed cadence: the next frame is due one period after this one was due (sleep overshoot
            # does not accumulate); after a stall of more than a period, restart from now
            deadline += self._period
            after = time.perf_counter()
            if deadline < after - self._period:
                deadline = after
            time.sleep(max(0.0, deadline - after))
