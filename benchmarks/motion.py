"""The motion matrix: what the frame table costs, and how well the wrench is compensated,
whatever the robot's motion; with the per-message peers in the same run.

Six kinds of motion, each from its own simulator here (closed-form joint positions,
velocities and accelerations at any instant, none of ftlog's own trajectory code):

- ``sines``: one sine a joint (``benchmarks/session_gen.py``'s session, as ``read.py`` times);
- ``sums``: three sines a joint of random amplitude and frequency (0.05–0.5 Hz), brought to
  rest (a quintic ramp of 1 s each way) for 2–4 s every 15–25 s;
- ``ptp``: point-to-point moves with trapezoidal velocity, every joint on one profile (the
  acceleration steps at each move's start, cruise, braking and stop), dwelling 0–0.6 s;
- ``via``: via-points every 0.6–1.5 s joined by quintics (position, velocity and
  acceleration continuous: a blended path, as MoveIt or a UR's movej with a blend radius
  makes; the jerk steps at every via-point), stopping at one in five;
- ``teleop``: band-limited noise (24 sines a joint, 0.03–1 Hz, amplitude falling as 1/f),
  its clock slowed to a stop for pauses of 1–4 s every 4–12 s (an operator letting go);
- ``walk``: a random walk of the velocity: the acceleration drawn afresh every 0.1 s
  (white, 1 rad/s², pulled back to the start over 2 s), a step at every draw.

Each at two rates: WrenchStamped 1 kHz with JointState 500 Hz carrying velocities, and
100 Hz with 79 Hz and no velocities (a driver republishing positions only); the joint
positions carry white noise of 5 µrad, the wrench the sensor's (0.2 N, 0.01 N·m) and a 60 N
push every 10 s (``session_gen``'s).

Per row: the frame table's seconds per minute of session (read, junction search, the rest
of the frame building; best of three), its ratio to the sines row of the same rate; the
collision-free moment residual of ``ftlog analyze`` (RMS of |ext_m| more than 0.5 s from a
push) against the sensor's floor (the moment noise, 0.01·√3 N·m); whole-process ``ftlog
convert`` against mcap_ros2 decoding every message, and whole-process ``ftlog analyze`` (every
output) against the per-frame Pinocchio pipeline (both peers from ``read.py``); ftlog
analyze's peak RSS.

Run: ``python benchmarks/motion.py [--minutes 10] [--kinds sines,ptp] [--rates 1000,100]
[--peers each|sines|none]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as `ftlog analyze` does
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
import polars as pl

sys.path.insert(0, str(Path(__file__).parent))

from read import mcap_ros2_arrays, per_message_pipeline, timed
from session_gen import CONTACT_EVERY_S, CONTACT_FIRST_S, CONTACT_S, Q0, Motion, write_session

import ftlog.timeline.frames as frames_mod
from ftlog.io.session import read_session
from ftlog.sim.scenarios import UR5_JOINTS
from ftlog.timeline.frames import build_frames

F = np.ndarray
State = tuple[F, F, F]
#: the sensor's moment noise (σ 0.01 N·m an axis): the floor of the moment residual, N·m
FLOOR_NM = 0.01 * np.sqrt(3.0)
#: the rates: (wrench Hz, joint Hz, the messages carry velocities)
RATES = {1000: (1000.0, 500.0, True), 100: (100.0, 79.0, False)}
JOINT_NOISE = 5e-6


def _smooth(u: F) -> State:
    """The quintic 0→1 ramp on u (clipped to [0, 1]) and its first two derivatives in u."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2), 30 * u**2 * (1 - u) ** 2, 60 * u * (1 - u) * (1 - 2 * u)


def _rests(
    duration_s: float,
    rng: np.random.Generator,
    every: tuple[float, float],
    length: tuple[float, float],
) -> F:
    """Rest windows (k, 2), s: the first at the start, then one ``every`` s apart."""
    out, t = [(0.0, 3.0)], 3.0
    while True:
        t += float(rng.uniform(*every))
        r = float(rng.uniform(*length))
        if t + r > duration_s:
            return np.array(out)
        out.append((t, t + r))
        t += r


def _gate(t: F, rests: F, ramp_s: float) -> State:
    """1 while moving, 0 at rest, a quintic ramp of ``ramp_s`` between (t (N,)): value and
    its two derivatives in t (N,) each."""
    e, de, dde = np.ones_like(t), np.zeros_like(t), np.zeros_like(t)
    for r0, r1 in rests:  # a loop over rests, a few a minute
        a, da, dda = _smooth((t - (r0 - ramp_s)) / ramp_s)
        b, db, ddb = _smooth((t - r1) / ramp_s)
        e -= a - b
        de -= (da - db) / ramp_s
        dde -= (dda - ddb) / ramp_s**2
    return e, de, dde


def sums(duration_s: float, rng: np.random.Generator) -> Motion:
    amp = rng.uniform(0.05, 0.25, (6, 3))
    f = rng.uniform(0.05, 0.5, (6, 3))
    ph = rng.uniform(0, 2 * np.pi, (6, 3))
    rests = _rests(duration_s, rng, (15.0, 25.0), (2.0, 4.0))

    def state(t: F) -> State:
        w = 2 * np.pi * f[None]
        arg = w * t[:, None, None] + ph[None]
        s = (amp * np.sin(arg)).sum(-1)
        ds = (amp * w * np.cos(arg)).sum(-1)
        dds = (-amp * w**2 * np.sin(arg)).sum(-1)
        e, de, dde = (v[:, None] for v in _gate(t, rests, 1.0))
        return Q0 + e * s, de * s + e * ds, dde * s + 2 * de * ds + e * dds

    return state


def ptp(duration_s: float, rng: np.random.Generator) -> Motion:
    starts, lengths, ramps, points = [], [], [], [Q0]
    t = 2.0
    while True:
        dur = float(rng.uniform(0.8, 2.5))
        if t + dur > duration_s - 2.0:
            break
        starts.append(t)
        lengths.append(dur)
        ramps.append(float(rng.uniform(0.2, 0.4)))
        points.append(Q0 + rng.uniform(-0.8, 0.8, 6))
        t += dur + (0.0 if rng.random() < 0.3 else float(rng.uniform(0.1, 0.6)))
    s0, m, r, p = np.array(starts), np.array(lengths), np.array(ramps), np.array(points)

    def state(t: F) -> State:
        i = np.clip(np.searchsorted(s0, t, side="right") - 1, 0, len(s0) - 1)
        u = np.clip((t - s0[i]) / m[i], 0.0, 1.0)
        before = t < s0[0]
        ri = r[i]
        vmax = 1.0 / (1.0 - ri)  # the cruise speed, in moves per move-length
        acc = vmax / ri
        up, down = u < ri, u > 1.0 - ri
        s = np.where(
            up,
            0.5 * acc * u**2,
            np.where(down, 1.0 - 0.5 * acc * (1.0 - u) ** 2, 0.5 * acc * ri**2 + vmax * (u - ri)),
        )
        ds = np.where(up, acc * u, np.where(down, acc * (1.0 - u), vmax))
        dds = np.where(up, acc, np.where(down, -acc, 0.0))
        moving = (u > 0.0) & (u < 1.0)
        ds, dds = ds * moving, dds * moving
        s = np.where(before, 0.0, s)
        d = p[i + 1] - p[i]
        q = p[i] + s[:, None] * d
        return q, (ds / m[i])[:, None] * d, (dds / m[i] ** 2)[:, None] * d

    return state


def via(duration_s: float, rng: np.random.Generator) -> Motion:
    knots, t = [0.0, 2.0], 2.0
    while t < duration_s:
        t += float(rng.uniform(0.6, 1.5))
        knots.append(t)
    tk = np.array(knots)
    pk = np.concatenate((Q0[None], Q0[None], Q0 + rng.uniform(-0.8, 0.8, (len(tk) - 2, 6))))
    # velocities at the via-points: the neighbours' slope (zero at a stop, one in five)
    vk = np.zeros_like(pk)
    vk[1:-1] = (pk[2:] - pk[:-2]) / (tk[2:] - tk[:-2])[:, None]
    vk[1] = 0.0
    vk[rng.random(len(tk)) < 0.2] = 0.0
    vk[-1] = 0.0
    ak = np.zeros_like(pk)  # (a blend through the via-point at no acceleration)

    def state(t: F) -> State:
        i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 2)
        h = (tk[i + 1] - tk[i])[:, None]
        u = np.clip((t - tk[i])[:, None] / h, 0.0, 1.0)
        p0, p1, v0, v1, a0, a1 = pk[i], pk[i + 1], vk[i] * h, vk[i + 1] * h, ak[i], ak[i + 1]
        # the quintic with these ends (in u): c0 + c1 u + … + c5 u⁵
        c3 = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
        c4 = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
        c5 = 6 * (p1 - p0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
        q = p0 + v0 * u + 0.5 * a0 * u**2 + c3 * u**3 + c4 * u**4 + c5 * u**5
        dq = v0 + a0 * u + 3 * c3 * u**2 + 4 * c4 * u**3 + 5 * c5 * u**4
        ddq = a0 + 6 * c3 * u + 12 * c4 * u**2 + 20 * c5 * u**3
        return q, dq / h, ddq / h**2

    return state


def teleop(duration_s: float, rng: np.random.Generator) -> Motion:
    f = np.exp(rng.uniform(np.log(0.03), np.log(1.0), (6, 24)))
    amp = 0.02 / f * rng.uniform(0.5, 1.0, (6, 24)) / np.sqrt(24)
    ph = rng.uniform(0, 2 * np.pi, (6, 24))
    rests = _rests(duration_s, rng, (4.0, 12.0), (1.0, 4.0))
    ramp = 0.5
    # the operator's clock: φ' = gate(t), so the noise stops in a pause and resumes there
    lo, hi = rests[:, 0] - ramp, rests[:, 1]

    def clock(t: F) -> F:
        """∫₀ᵗ gate: t less each rest's share (its ramps' integrals in closed form)."""
        phi = t.copy()
        for a, b in zip(lo, hi, strict=True):
            for start, sign in ((a, 1.0), (b, -1.0)):
                u = np.clip((t - start) / ramp, 0.0, 1.0)
                integral = ramp * (2.5 * u**4 - 3 * u**5 + u**6)  # ∫ of the quintic ramp
                phi -= sign * (integral + np.maximum(t - start - ramp, 0.0))
        return phi

    def state(t: F) -> State:
        phi = clock(t)
        e, de, _ = _gate(t, rests, ramp)
        w = 2 * np.pi * f[None]
        arg = w * phi[:, None, None] + ph[None]
        n = (amp * np.sin(arg)).sum(-1) - (amp * np.sin(ph)).sum(-1)
        dn = (amp * w * np.cos(arg)).sum(-1)
        ddn = (-amp * w**2 * np.sin(arg)).sum(-1)
        e, de = e[:, None], de[:, None]
        return Q0 + n, dn * e, ddn * e**2 + dn * de

    return state


def walk(duration_s: float, rng: np.random.Generator) -> Motion:
    h, tau = 0.1, 2.0
    k = int(np.ceil(duration_s / h)) + 2
    q, v, a = np.zeros((k, 6)), np.zeros((k, 6)), np.zeros((k, 6))
    q[0] = Q0
    for i in range(k - 1):  # a loop over the draws, ten a second (a simulator, not ftlog)
        a[i] = rng.normal(0.0, 1.0, 6) - 2 * v[i] / tau - (q[i] - Q0) / tau**2
        if i * h < 2.0:
            a[i] = 0.0  # at rest at the start
        v[i + 1] = v[i] + a[i] * h
        q[i + 1] = q[i] + v[i] * h + 0.5 * a[i] * h * h

    def state(t: F) -> State:
        i = np.minimum((t / h).astype(np.int64), k - 2)
        s = (t - i * h)[:, None]
        return q[i] + v[i] * s + 0.5 * a[i] * s * s, v[i] + a[i] * s, a[i] + 0 * s

    return state


KINDS: dict[str, Callable[[float, np.random.Generator], Motion] | None] = {
    "sines": None,
    "sums": sums,
    "ptp": ptp,
    "via": via,
    "teleop": teleop,
    "walk": walk,
}


class _Stages:
    """Wall time spent in the frame building's junction search (patched in ``frames``)."""

    def __init__(self) -> None:
        self.junctions = 0.0
        self._orig = frames_mod.find_junctions

    def __enter__(self) -> _Stages:
        def timed_search(*a, **k):  # type: ignore[no-untyped-def]
            t = time.perf_counter()
            try:
                return self._orig(*a, **k)
            finally:
                self.junctions += time.perf_counter() - t

        frames_mod.find_junctions = timed_search
        return self

    def __exit__(self, *exc: object) -> None:
        frames_mod.find_junctions = self._orig


def frame_table(path: Path) -> tuple[float, float, float, float]:
    """Best of three: (read, junction search, the rest of the frame building, the CPU
    seconds of all three), s."""
    best = (float("inf"), 0.0, 0.0, 0.0)
    for _ in range(3):
        c0, t0 = time.process_time(), time.perf_counter()
        rec = read_session(path)
        t1 = time.perf_counter()
        with _Stages() as st:
            build_frames(rec.wrench, rec.joints, UR5_JOINTS)
        t2 = time.perf_counter()
        if t2 - t0 < sum(best[:3]):
            best = (t1 - t0, st.junctions, t2 - t1 - st.junctions, time.process_time() - c0)
    return best


#: runs ``ftlog`` with argv[2:] and writes its peak RSS (its own VmHWM, kB: a forked
#: child's ru_maxrss starts at its parent's) to the file argv[1] as it exits
_LAUNCH = """
import atexit, re, sys
out = sys.argv.pop(1)
def peak():
    with open('/proc/self/status') as fh, open(out, 'w') as o:
        o.write(re.search(r'VmHWM:\\s*(\\d+)', fh.read()).group(1))
atexit.register(peak)
sys.argv[0] = 'ftlog'
from ftlog.cli.main import main
main()
"""


def whole_process(args: list[str]) -> tuple[float, float]:
    """Wall time (s) and peak RSS (MiB) of ``ftlog ARGS`` in its own process."""
    with tempfile.NamedTemporaryFile("r") as peak:
        t = time.perf_counter()
        code = subprocess.run([sys.executable, "-c", _LAUNCH, peak.name, *args]).returncode
        wall = time.perf_counter() - t
        if code not in (0, 3):  # (3: finished, with warnings)
            raise SystemExit(f"ftlog {' '.join(args)}: exit {code}")
        return wall, int(peak.read() or 0) / 1024


def residual(out: Path, minutes: float) -> float:
    """RMS of the estimated external moment (N·m) over valid frames more than 0.5 s from a
    push."""
    df = pl.read_parquet(out / "frames.parquet", columns=["t_ns", "valid", *_EXT])
    t = (df["t_ns"].to_numpy() - df["t_ns"][0]) * 1e-9
    starts = np.arange(CONTACT_FIRST_S, minutes * 60.0, CONTACT_EVERY_S)
    j = np.clip(np.searchsorted(starts, t), 1, len(starts) - 1)
    gap = np.minimum(
        np.abs(t - starts[j - 1] - CONTACT_S / 2), np.abs(t - starts[j] - CONTACT_S / 2)
    )
    ok = df["valid"].to_numpy() & (gap > 0.5 + CONTACT_S / 2)
    m = np.stack([df[c].to_numpy() for c in _EXT], axis=1)[ok]
    return float(np.sqrt(np.mean(np.sum(m * m, axis=1))))


_EXT = ["ext_mx_nm", "ext_my_nm", "ext_mz_nm"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--rates", default="1000,100", help="1000 (1 kHz/500 Hz), 100 (100/79 Hz)")
    ap.add_argument(
        "--peers",
        choices=("each", "sines", "none"),
        default="each",
        help="run the peers on every row, or on the sines row of each rate only (their cost "
        "is per message and per frame: the rows of a rate have the same counts)",
    )
    ap.add_argument("--keep", type=Path, help="keep the sessions in this folder")
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory()
    where = args.keep or Path(tmp.name)
    where.mkdir(parents=True, exist_ok=True)
    rows = []
    for rate in (int(r) for r in args.rates.split(",")):
        w_hz, j_hz, vel = RATES[rate]
        sines_per_min = None
        peers: tuple[float, float] | None = None
        for kind in args.kinds.split(","):
            path = where / f"{kind}_{rate}.mcap"
            if not path.exists():
                make = KINDS[kind]
                motion = make(args.minutes * 60.0, np.random.default_rng(7)) if make else None
                write_session(path, args.minutes, 0, 0, motion, w_hz, j_hz, vel, JOINT_NOISE)
            t_read, t_junc, t_rest, cpu = frame_table(path)
            per_min = (t_read + t_junc + t_rest) / args.minutes
            if kind == "sines" or sines_per_min is None:
                sines_per_min = per_min
            out = where / f"{kind}_{rate}_out"
            t_conv, _ = whole_process(["convert", str(path), "--out", str(out) + ".parquet", "-q"])
            t_an, rss = whole_process(["analyze", str(path), "--out", str(out), "-q"])
            res = residual(out, args.minutes)
            row = {
                "motion": kind,
                "rates": f"{w_hz:g}/{j_hz:g} Hz" + ("" if vel else ", no dq"),
                "table_s_per_min": per_min,
                "read": t_read,
                "junctions": t_junc,
                "rest": t_rest,
                "vs_sines": per_min / sines_per_min,
                "residual": res,
                "convert": t_conv,
                "analyze": t_an,
                "rss": rss,
                "cpu_per_min": cpu / args.minutes,
            }
            if args.peers == "each" or (args.peers == "sines" and kind == "sines"):
                row["mcap_ros2"], _ = timed(lambda p=path: mcap_ros2_arrays(p))
                row["pipeline"], _ = timed(lambda p=path: per_message_pipeline(p))
                peers = (row["mcap_ros2"], row["pipeline"])
            elif args.peers == "sines" and peers is not None:
                row["mcap_ros2"], row["pipeline"] = peers
            rows.append(row)
            print(_line(row), flush=True)
    print(f"\n{args.minutes:g}-minute sessions; the sensor's moment floor {FLOOR_NM:.4f} N·m\n")
    print(_HEAD)
    for row in rows:
        print(_line(row))


_HEAD = (
    "| motion | rates | frame table s/min (CPU s/min) | read / junctions / rest | × sines "
    "| residual N·m (× floor) | convert s (× mcap_ros2) | analyze s (× pipeline) "
    "| analyze RSS MiB |\n"
    "|---|---|---|---|---|---|---|---|---|"
)


def _line(r: dict) -> str:  # type: ignore[type-arg]
    tot = r["read"] + r["junctions"] + r["rest"]
    shares = " / ".join(f"{100 * r[k] / tot:.0f} %" for k in ("read", "junctions", "rest"))
    conv = f"{r['convert']:.2f}"
    an = f"{r['analyze']:.2f}"
    if "mcap_ros2" in r:
        conv += f" ({r['mcap_ros2'] / r['convert']:.1f}×)"
        an += f" ({r['pipeline'] / r['analyze']:.1f}×)"
    return (
        f"| {r['motion']} | {r['rates']} | {r['table_s_per_min']:.3f} ({r['cpu_per_min']:.3f}) | "
        f"{shares} | "
        f"{r['vs_sines']:.2f} | {r['residual']:.4f} ({r['residual'] / FLOOR_NM:.2f}×) | "
        f"{conv} | {an} | {r['rss']:.0f} |"
    )


if __name__ == "__main__":
    main()
