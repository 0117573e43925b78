"""Localization over a variety of simulated UR5 sessions whose contacts lie on the collision
meshes: median, p90, link right, Eq. 39's worst, flagged and confidently wrong contacts, and
the coverage of ``r95_m`` (the share of true points within it, and within 3× it).

    python benchmarks/localization.py --out /tmp/loc [--seeds 4] [--only moving-exact]

Sessions are simulated once into ``--out`` (kept between runs) and analyzed with
``ftlog.analyze`` as a user runs it (default options unless the row says otherwise), with
the test data's meshes through ``package_paths``. Needs ``pip install -e '.[test]'``.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from ftlog.sim.session import SensorNoise

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"

# name: (scenario, simulate options, analyze options)
ROWS: dict[str, tuple[str, dict[str, Any], dict[str, Any]]] = {
    "moving-exact": ("moving-6dof", {}, {}),
    "moving-no-turn": ("moving-6dof", {"turn": False}, {}),
    "moving-mixed": ("moving-6dof", {"no_turn_share": 0.4, "duration_s": 45.0}, {}),
    "still-no-turn": ("moving-6dof", {"motion": "still", "turn": False}, {}),
    "still-turning": ("moving-6dof", {"motion": "still"}, {}),
    "still-turning-paper": ("moving-6dof", {"motion": "still"}, {"method": "paper"}),
    "moving-3pct-3mm": ("moving-6dof", {"mass_error": 0.03, "com_error_m": 0.003}, {}),
    "moving-100hz": (
        "moving-6dof",
        {"wrench_hz": 100, "joint_hz": 79, "joint_velocities": False},
        {},
    ),
    "moving-125hz": ("moving-6dof", {"wrench_hz": 125, "joint_hz": 125}, {}),
    # point-to-point moves (trapezoidal profiles: the acceleration steps), with joint noise
    "moving-ptp": ("moving-6dof", {"motion": "ptp", "joint_noise_rad": 2e-5}, {}),
    "moving-ptp-125hz": (
        "moving-6dof",
        {"motion": "ptp", "wrench_hz": 125, "joint_hz": 125, "joint_velocities": False},
        {},
    ),
    "moving-jnoise": ("moving-6dof", {"joint_noise_rad": 2e-5}, {}),
    # contacts 3-6 cm off the link axes, not on the meshes the analysis is given (shapes
    # that do not follow the contacts: the analysis must notice, not pull points onto them)
    "off-mesh": ("moving-6dof", {"on_mesh": False}, {}),
    "moving-noisy": (
        "moving-6dof",
        {"noise": SensorNoise(force_sigma_n=0.5, moment_sigma_nm=0.03), "joint_noise_rad": 2e-5},
        {},
    ),
}


def _one(job: tuple[str, int, Path]) -> dict[str, Any]:
    import ftlog

    row, seed, out = job
    scenario, sim, opts = ROWS[row]
    path = out / f"{row}_{seed}.mcap"
    if not path.exists():
        sim = dict(sim)
        meshes = [DATA] if sim.pop("on_mesh", True) else None
        ftlog.simulate(scenario, path, seed=seed, package_paths=meshes, **sim)
    a = ftlog.analyze(path, package_path=[DATA], **opts)
    err = a.errors
    if err is None:
        return {"row": row, "seed": seed, "n": 0}
    ev = a.events.select("event_id", "localized", "r95_m", "link_share")
    j = err.join(ev, on="event_id", how="left")
    return {"row": row, "seed": seed, "table": j.to_dicts()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/ftlog-loc"))
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--first-seed", type=int, default=11)
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = args.only or list(ROWS)
    jobs = [
        (r, s, args.out) for r in rows for s in range(args.first_seed, args.first_seed + args.seeds)
    ]
    with ProcessPoolExecutor(args.jobs) as ex:
        results = list(ex.map(_one, jobs))
    print(
        "| row | contacts | found | localized | median mm | p90 mm | max mm | link right "
        "| Eq. 39 max % | wrong > 20 mm | in r95 | beyond 3×r95 |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    everything: list[dict[str, Any]] = []
    for r in rows:
        t = [x for res in results if res["row"] == r for x in res.get("table", [])]
        if ROWS[r][2].get("method") != "paper":  # "all" is ftlog's own method
            everything += t
        print(_line(r, t))
    print(_line("all (ftlog)", everything))


def _line(name: str, t: list[dict[str, Any]]) -> str:
    found = [x for x in t if x["detected"]]
    loc = [x for x in found if x["localized"] and x["pos_err_m"] is not None]
    e = np.array([x["pos_err_m"] for x in loc]) * 1e3
    link = sum(bool(x["link_ok"]) for x in loc)
    paper = max((x["pos_pct_paper"] for x in loc), default=float("nan"))
    wrong = sum(1 for v in e if v > 20)
    r95 = np.array([np.nan if x["r95_m"] is None else x["r95_m"] for x in loc], dtype=float)
    r95 *= 1e3
    has = np.isfinite(r95)
    inside = f"{np.mean(e[has] <= r95[has]):.0%}" if has.any() else "—"
    beyond = int(np.sum(e[has] > 3 * r95[has]))
    med = float(np.median(e)) if len(e) else float("nan")
    p90 = float(np.percentile(e, 90)) if len(e) else float("nan")
    mx = float(e.max()) if len(e) else float("nan")
    return (
        f"| {name} | {len(t)} | {len(found)} | {len(loc)} | {med:.2f} | {p90:.2f} | {mx:.1f} "
        f"| {link}/{len(loc)} | {paper:.2f} | {wrong} | {inside} | {beyond} |"
    )


if __name__ == "__main__":
    main()
