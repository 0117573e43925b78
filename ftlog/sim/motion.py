"""Analytic joint trajectories and contact force profiles for simulated sessions.

Everything here is a closed-form function of time, so the simulator knows the exact joint
state (and so the exact wrench) at every sample instant, jittered or not.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ContactSpec",
    "PtpTrajectory",
    "RampTrajectory",
    "SineTrajectory",
    "Trajectory",
    "ptp_moves",
]

F64 = NDArray[np.float64]


def _smoothstep(u: F64) -> tuple[F64, F64, F64]:
    """Quintic 0→1 ramp on u in [0, 1] (clipped) and its first two derivatives in u."""
    u = np.clip(u, 0.0, 1.0)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    ds = 30 * u**2 * (1 - u) ** 2
    dds = 60 * u * (1 - u) * (1 - 2 * u)
    return s, ds, dds


class Trajectory(Protocol):
    """A joint trajectory known in closed form."""

    @property
    def duration_s(self) -> float:
        """Length of the session, s."""
        ...

    def state(self, t: F64) -> tuple[F64, F64, F64]:
        """Exact ``q, dq, ddq`` at times ``t`` (s, shape (N,)), each of shape (N, J)."""
        ...


@dataclass(frozen=True)
class RampTrajectory:
    """At rest at ``q0`` until ``t_start_s``, then constant accelerations ``ddq`` (J,)."""

    q0: F64
    ddq: F64
    t_start_s: float
    duration_s: float

    def state(self, t: F64) -> tuple[F64, F64, F64]:
        """Exact ``q, dq, ddq`` at times ``t`` (s, shape (N,)), each of shape (N, J)."""
        dt = np.maximum(np.asarray(t, dtype=float) - self.t_start_s, 0.0)[:, None]
        moving = (dt > 0).astype(float)
        return (
            self.q0[None] + 0.5 * self.ddq[None] * dt**2,
            self.ddq[None] * dt,
            self.ddq[None] * moving,
        )


@dataclass(frozen=True)
class SineTrajectory:
    """``q(t) = q0 + e(t) Σ_k A_k sin(2π f_k t + φ_k)`` per joint, where the envelope ``e``
    rises from 0 to 1 over ``ramp_s`` after ``rest_start_s`` and falls back to 0 over
    ``ramp_s`` before ``duration_s - rest_end_s``: the robot rests (and is free) at both ends.

    Attributes
    ----------
    q0 : ndarray, shape (J,)
    amp, freq, phase : ndarray, shape (J, K)
        rad, Hz, rad.
    """

    q0: F64
    amp: F64
    freq: F64
    phase: F64
    duration_s: float
    rest_start_s: float = 1.5
    rest_end_s: float = 1.5
    ramp_s: float = 1.0

    def _envelope(self, t: F64) -> tuple[F64, F64, F64]:
        r = self.ramp_s
        up, dup, ddup = _smoothstep((t - self.rest_start_s) / r)
        t_down = self.duration_s - self.rest_end_s - r
        dn, ddn, dddn = _smoothstep((t - t_down) / r)
        return up - dn, (dup - ddn) / r, (ddup - dddn) / r**2

    def state(self, t: F64) -> tuple[F64, F64, F64]:
        """Exact ``q, dq, ddq`` at times ``t`` (s, shape (N,)), each of shape (N, J)."""
        t = np.asarray(t, dtype=float)[:, None, None]
        w = 2 * np.pi * self.freq[None]
        arg = w * t + self.phase[None]
        s = (self.amp[None] * np.sin(arg)).sum(-1)
        ds = (self.amp[None] * w * np.cos(arg)).sum(-1)
        dds = (-self.amp[None] * w**2 * np.sin(arg)).sum(-1)
        e, de, dde = (x[:, None] for x in self._envelope(t[:, 0, 0]))
        q = self.q0[None] + e * s
        dq = de * s + e * ds
        ddq = dde * s + 2 * de * ds + e * dds
        return q, dq, ddq


def _trapezoid(u: F64, r: F64) -> tuple[F64, F64, F64]:
    """Trapezoidal 0→1 velocity profile on u in [0, 1] (clipped): constant acceleration
    over the first ``r`` of the move, cruise, constant deceleration over the last ``r``
    (``r`` ≤ 0.5); the position and its first two derivatives in u. The acceleration
    steps at the move's start and end and at both ends of its cruise."""
    u = np.clip(u, 0.0, 1.0)
    v = 1.0 / (1.0 - r)  # cruise speed
    a = v / r
    up, down = u < r, u > 1.0 - r
    s = np.where(
        up,
        0.5 * a * u**2,
        np.where(down, 1.0 - 0.5 * a * (1.0 - u) ** 2, 0.5 * a * r**2 + v * (u - r)),
    )
    ds = np.where(up, a * u, np.where(down, a * (1.0 - u), v))
    dds = np.where(up, a, np.where(down, -a, 0.0))
    inside = (u > 0.0) & (u < 1.0)
    return s, ds * inside, dds * inside


@dataclass(frozen=True)
class PtpTrajectory:
    """Point-to-point moves as industrial controllers make them: from each waypoint to the
    next along a straight line in joint space with a trapezoidal velocity profile (every
    joint synchronized), a dwell at each waypoint. Moves start and stop with a step in
    acceleration, which no polynomial window follows.

    Attributes
    ----------
    waypoints : ndarray, shape (K + 1, J)
        rad (m for a prismatic joint); the first is the rest pose before the first move.
    starts_s, moves_s, ramps : ndarray, shape (K,)
        Each move's start (s), length (s) and accelerating share of its length (≤ 0.5).
    """

    waypoints: F64
    starts_s: F64
    moves_s: F64
    ramps: F64
    duration_s: float

    def state(self, t: F64) -> tuple[F64, F64, F64]:
        """Exact ``q, dq, ddq`` at times ``t`` (s, shape (N,)), each of shape (N, J)."""
        t = np.asarray(t, dtype=float)
        k = np.clip(np.searchsorted(self.starts_s, t, side="right") - 1, 0, None)
        T = self.moves_s[k]
        s, ds, dds = _trapezoid((t - self.starts_s[k]) / T, self.ramps[k])
        before = t < self.starts_s[0]
        s = np.where(before, 0.0, s)
        delta = self.waypoints[k + 1] - self.waypoints[k]
        q = self.waypoints[k] + delta * s[:, None]
        return q, delta * (ds / T)[:, None], delta * (dds / T**2)[:, None]


def ptp_moves(
    q0: F64, reach: F64, duration_s: float, rng: np.random.Generator, rest_s: float = 1.5
) -> PtpTrajectory:
    """Moves of 0.8–2 s (a fifth to two fifths of each accelerating) between waypoints drawn
    within ``reach`` (J,) of ``q0`` (J,), dwelling 0–0.6 s at each (0: the next move starts
    the instant the last one stops), at rest for ``rest_s`` at both ends."""
    starts, moves, ramps, points = [], [], [], [np.asarray(q0, dtype=float)]
    t = rest_s
    while True:
        dur = float(rng.uniform(0.8, 2.0))
        if t + dur > duration_s - rest_s:
            break
        starts.append(t)
        moves.append(dur)
        ramps.append(float(rng.uniform(0.2, 0.4)))
        points.append(q0 + reach * rng.uniform(-1.0, 1.0, len(q0)))
        t += dur + float(rng.choice([0.0, rng.uniform(0.1, 0.6)]))
    if not starts:  # too short a session for one move: it rests
        starts, moves, ramps, points = [duration_s], [1.0], [0.25], points * 2
    return PtpTrajectory(
        np.array(points), np.array(starts), np.array(moves), np.array(ramps), duration_s
    )


@dataclass(frozen=True)
class ContactSpec:
    """One simulated contact: a force applied at a point fixed on a link.

    The magnitude follows ``peak_n · sin²(π u)``, ``u = (t - t_start_s) / duration_s`` (or a
    plateau with 0.2 s ramps), modulated at ``osc_hz`` between ``1 − osc_depth`` and 1;
    the direction turns by ``turn_rad`` about ``turn_axis`` (both in the world frame, the
    URDF root's: an object pushing on the robot) and equals ``direction`` at the peak
    (u = 0.5).
    """

    link: str
    p_link: F64
    t_start_s: float
    duration_s: float
    peak_n: float
    direction: F64
    turn_axis: F64
    turn_rad: float
    osc_hz: float = 0.0  # the magnitude oscillates at this rate (stick-slip)…
    osc_depth: float = 0.0  # …between (1 − depth) and 1 of its envelope
    plateau: bool = False  # the envelope rises and falls over 0.2 s, flat between
    #: the point slides by this much (link frame, m) from the contact's start to its end,
    #: through ``p_link`` at the peak (None: a fixed point)
    slide: F64 | None = None

    def points(self, t: F64) -> F64:
        """The point on the link (link frame, m) at times ``t`` (N,): shape (N, 3)."""
        t = np.asarray(t, dtype=float)
        if self.slide is None:
            return np.broadcast_to(self.p_link, (len(t), 3))
        u = np.clip((t - self.t_start_s) / self.duration_s, 0.0, 1.0)
        out: F64 = self.p_link[None] + (u - 0.5)[:, None] * self.slide[None]
        return out

    @property
    def t_peak_s(self) -> float:
        return self.t_start_s + 0.5 * self.duration_s

    def force(self, t: F64) -> F64:
        """Force on the robot (N, world frame) at times ``t`` (N,): shape (N, 3), zero
        outside the contact."""
        t = np.asarray(t, dtype=float)
        u = (t - self.t_start_s) / self.duration_s
        inside = (u > 0) & (u < 1)
        if self.plateau:
            ramp = min(0.2 / self.duration_s, 0.5)
            env = np.sin(0.5 * np.pi * np.clip(np.minimum(u, 1 - u) / ramp, 0, 1)) ** 2
        else:
            env = np.sin(np.pi * u) ** 2
        if self.osc_hz:
            phase = 2 * np.pi * self.osc_hz * (t - self.t_start_s)
            env = env * (1.0 - self.osc_depth * (0.5 - 0.5 * np.cos(phase)))
        mag = np.where(inside, self.peak_n * env, 0.0)
        ang = (np.clip(u, 0, 1) - 0.5) * self.turn_rad
        k = self.turn_axis
        d = self.direction
        c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
        rot = d[None] * c + np.cross(k, d)[None] * s + (k @ d) * k[None] * (1 - c)
        return rot * mag[:, None]  # type: ignore[no-any-return]
