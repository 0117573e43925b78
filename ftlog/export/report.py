"""``report.md``: a human-readable account of one analysis."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from ftlog import __version__
from ftlog.contact.evidence import NORMAL_REACH_M
from ftlog.contact.localize import LocalizeSettings
from ftlog.engine.checks import FAR_EXCESS
from ftlog.engine.result import Analysis
from ftlog.export.atomic import write_text
from ftlog.export.markdown import md_table
from ftlog.metrics.calibration import LocalizedContact, calibration
from ftlog.rows import row_norms


def _vec(v: np.ndarray, fmt: str = "{:.4g}") -> str:
    return "(" + ", ".join(fmt.format(float(x)) for x in v) + ")"


CAPTIONS = {
    "force.png": "|F_ext| over the session, the on/off levels and the events",
    "events.png": "the force profile of each event",
    "points.png": "each contact point and its lines of action in the link's frame",
    "residual.png": "the collision-free residual against the noise model",
    "errors.png": "position error against distance and force",
}


def _detectable(a: Analysis) -> list[str]:
    """What the analysis could and could not have detected, before anything else."""
    thr = a.detection.thresholds
    out = [
        "## What this analysis could detect",
        "",
        f"- contacts whose |F_ext| rose above the on-level, {thr.on_n:.3g} N (the "
        f"residual's noise {thr.noise_n:.3g} N); anything weaker was not seen",
    ]
    x = a.robot.excess_x
    if np.isfinite(x):
        out.append(
            f"- the model's collision-free residual is {x:.1f}× the sensor's own noise"
            + (
                ": **the robot's own load is not explained** — the on-level is that high "
                "because of it, and the points are less sure (see the warnings)"
                if x > FAR_EXCESS
                else ""
            )
        )
    elif a.robot.model.external:
        out.append("- the wrench is an external estimate: its own noise sets the on-level")
    return [*out, ""]


def _true_tool(truth: dict[str, Any] | None) -> tuple[float, np.ndarray] | None:
    """The ground truth's tool (mass, kg; centre of mass (3,), sensor frame), when it has a
    well-formed one (a recording's content is untrusted)."""
    try:
        known = (truth or {})["tool"]
        mass, com = float(known["mass_kg"]), np.asarray(known["com_sensor_m"], float)
    except (KeyError, TypeError, ValueError):
        return None
    return (mass, com) if com.shape == (3,) and mass > 0 else None


def _tracks_section(a: Analysis) -> list[str]:
    """The contacts that slide: each one's point per window of its time (``tracks.parquet``);
    nothing when none does."""
    rows = [
        (
            e.event_id,
            tp.window,
            f"{(tp.t_ns - a.recording.start_ns) * 1e-9:.3f}",
            tp.link,
            _vec(tp.p_link * 1e3, "{:.1f}"),
            f"{tp.r95_m * 1e3:.1f}",
        )
        for e in a.localization.events
        for tp in e.loc.track
    ]
    if not rows:
        return []
    cols = ("event_id", "window", "t (s)", "link", "point, link frame (mm)", "r95 (mm)")
    return [
        "### Contacts that slide",
        "",
        "Each is unlocalized (no one point stands for it); its point fitted on each window of "
        "its time (`tracks.parquet`):",
        "",
        md_table(cols, rows),
        "",
    ]


#: an event lasting this long or longer (s: a hand guiding the arm, a held push) gets its
#: force profile in the report
LONG_CONTACT_S = 2.0
#: ... over this many equal stretches of its time
PROFILE_PARTS = 10


def _long_contacts_section(a: Analysis) -> list[str]:
    """The events lasting :data:`LONG_CONTACT_S` or longer with their force profile: the
    mean |F_ext| (N) over each of :data:`PROFILE_PARTS` equal stretches of the event's
    time, and its mean and largest; nothing when no event lasts that long."""
    t = a.timeline.frames.t_ns
    ext = a.compensation.external
    rows = []
    for e in a.localization.events:
        dur_s = (e.t_end_ns - e.t_start_ns) * 1e-9
        if dur_s < LONG_CONTACT_S:
            continue
        sel = (t >= e.t_start_ns) & (t < e.t_end_ns)
        f = row_norms(ext[sel, :3])
        ok = np.isfinite(f)
        if not ok.any():
            continue
        part = ((t[sel] - e.t_start_ns) * PROFILE_PARTS // (e.t_end_ns - e.t_start_ns)).clip(
            0, PROFILE_PARTS - 1
        )
        means = [
            f"{float(f[ok & (part == k)].mean()):.1f}" if (ok & (part == k)).any() else "–"
            for k in range(PROFILE_PARTS)
        ]
        rows.append(
            (
                e.event_id,
                f"{(e.t_start_ns - a.recording.start_ns) * 1e-9:.3f}",
                f"{dur_s:.2f}",
                f"{float(f[ok].mean()):.1f}",
                f"{float(f[ok].max()):.1f}",
                " ".join(means),
            )
        )
    if not rows:
        return []
    cols = ("event_id", "start (s)", "duration (s)", "mean |F| (N)", "max |F| (N)", "profile")
    return [
        "### Long contacts",
        "",
        f"Events of {LONG_CONTACT_S:g} s or longer (a hand guiding the arm, a held push): "
        f"|F_ext|'s mean over each tenth of the event's time, N (profile, first to last):",
        "",
        md_table(cols, rows),
        "",
    ]


def _calibration_section(a: Analysis) -> list[str]:
    """The reliability of the localized contacts' shares and r95 against the ground truth
    (:mod:`ftlog.metrics.calibration`); nothing when none is localized."""
    if a.scores.score is None:
        return []
    by_id = {e.event_id: e for e in a.localization.events}
    found = []
    for c in a.scores.score.contacts:
        ev = by_id.get(c.event_id) if c.event_id is not None else None
        if ev is None or not ev.loc.localized or c.errors is None:
            continue
        if np.isfinite(ev.loc.share) and np.isfinite(ev.loc.r95_m):
            found.append(
                LocalizedContact(ev.loc.share, ev.loc.r95_m, c.link_ok, c.errors.pos_err_m)
            )
    if not found:
        return []
    rows = [
        (
            r.label,
            r.n,
            f"{r.right}/{r.n}",
            f"{r.within}/{r.n}",
            f"{r.within3}/{r.n}",
            f"{r.worst:.2f}",
        )
        for r in calibration(found)
    ]
    cols = (
        "localized contacts",
        "n",
        "right link",
        "within r95",
        "within 3× r95",
        "worst error / r95",
    )
    return [
        "### Calibration of shares and r95",
        "",
        md_table(cols, rows),
        "",
        "A share of 0.9 or more should be on the right link at least 95 % of the time; r95 "
        "should hold the true point for 95 % of the contacts (90 % over a session's few), "
        "and 3× r95 every one.",
        "",
    ]


def render(
    a: Analysis,
    events: pl.DataFrame,
    errors: pl.DataFrame | None,
    pictures: list[str] | None = None,
) -> str:
    """The report's Markdown text (``pictures``: the figures written beside it)."""
    rec, fr, m = a.recording, a.timeline.frames, a.robot.model
    dur = (rec.end_ns - rec.start_ns) * 1e-9
    out = [
        f"# ftlog report: {Path(rec.path).name}",
        "",
        f"ftlog {__version__}; {len(a.localization.events)} events in {dur:.3f} s.",
        "",
        *_detectable(a),
    ]
    out += [
        "## Session",
        "",
        f"- file: `{rec.path}` ({rec.format})",
        f"- time: {rec.start_ns} … {rec.end_ns} ns ({dur:.3f} s)",
        f"- wrench: `{rec.wrench.topic}` in frame `{rec.wrench.frame_id or '(none)'}`"
        + (f"; {rec.frame_note}" if rec.frame_note else ""),
        f"- joints: `{rec.joints.topic}`",
        f"- wrench convention: {a.robot.wrench_scale.summary()}",
        "- wrench kind: "
        + (
            "external (an estimate of the external wrench alone, taken as it is: no model "
            "prediction; bias tracked, contacts on the links beyond its frame)"
            if a.robot.model.external
            else "measured (the sensor's reading; the robot's own load predicted and taken out)"
        ),
        *(f"- note: {n}" for n in rec.notes),
        "",
    ]
    rows = []
    for t in rec.topics:
        span = (t.last_ns - t.first_ns) * 1e-9
        rate = (t.count - 1) / span if span > 0 and t.count > 1 else float("nan")
        rows.append((t.topic, t.type, t.count, rate))
    out += [md_table(("topic", "type", "messages", "rate (Hz)"), rows), ""]
    carried = sum(b.mass for b in m.bodies)
    out += [
        "## Robot",
        "",
        f"- URDF: {a.robot.urdf_source} (robot `{m.urdf.name}`)",
        f"- sensor link: `{m.sensor}`; carried mass {carried:.3f} kg in {len(m.bodies)} "
        f"rigid bodies ({m.bodies[0].mass:.3f} kg fixed below the sensor)",
        f"- joints ({m.n_joints}): " + ", ".join(f"`{j}`" for j in m.joint_names),
        "- meshes: "
        + (rec.mesh_note or "every mesh the description names was found (or none named)"),
    ]
    out += [f"  - {line}" for line in rec.mesh_sources]
    if rec.unwrapped:
        out.append(
            "- continuous joints reported wrapped (a turn taken out at each jump of more than "
            "π): " + ", ".join(f"`{j}` {k}×" for j, k in sorted(rec.unwrapped.items()))
        )
    out += [
        "",
    ]
    acc = fr.accel
    n_frames = a.timeline.n_frames if a.timeline.n_frames >= 0 else len(fr.t_ns)
    n_valid = a.timeline.n_valid if a.timeline.n_valid >= 0 else int(fr.valid.sum())
    out += [
        "## Frame table",
        "",
        f"- {n_frames} wrench frames, {n_valid} with a known joint state; "
        f"joint period {fr.joint_period_s * 1e3:.3f} ms; {fr.n_gaps} joint-state gaps",
        f"- velocities: {fr.velocity_source}",
    ]
    out += [f"- joint time line: {src}" for src in fr.sources]
    how = (
        "chosen per joint to minimize the predicted error (noise through the filter "
        "against bias at the motion's own spectrum)"
        if acc.mode == "auto"
        else "fixed by --accel-window"
    )
    out += [
        f"- accelerations: centred Savitzky–Golay on positions, {how}; zero-phase "
        f"(offline); {acc.still_s:.2f} s still (every joint's derivatives within the "
        "filter's noise: inertial terms zero there)",
    ]
    if acc.n_steps:
        per = ", ".join(f"`{j}` {len(v)}" for j, v in acc.steps_ns.items() if len(v))
        out.append(
            f"- acceleration steps (a trapezoidal profile's starts, cruises and stops): "
            f"{acc.n_steps} found ({per}); no window crosses one, the samples beside "
            "each fitted across it (quadratics joined there)"
        )
    if len(acc.kinks_ns):
        out.append(
            f"- kinks (the jerk steps where a smooth ramp starts or ends): {len(acc.kinks_ns)} "
            "found, every joint of their time line fitted across each (quintics joined there)"
        )
    out += [""]
    frows = [
        (
            j,
            f.order,
            f.window,
            f"{f.window_s * 1e3:.1f}",
            f"{f.noise:.3g}",
            f"{f.accel_noise:.3g}",
            f"{f.accel_error:.3g}",
        )
        for j, f in acc.joints.items()
    ]
    fcols = (
        "joint",
        "order",
        "window",
        "window (ms)",
        "position noise σ",
        "ddq noise (rad/s²)",
        "predicted ddq error (rad/s²)",
    )
    out += [md_table(fcols, frows), ""]
    if a.robot.predicted_noise is not None:
        pf, pm = a.robot.predicted_noise
        out += [
            f"- predicted wrench error from the acceleration estimates: {pf:.3g} N (RMS |F|), "
            f"{pm:.3g} N·m (RMS |M|)",
            "",
        ]
    b = a.compensation.bias
    if b.mode == "tracked":
        how = (
            f"tracked: {b.n_rest} rest window(s) and {len(b.windows_ns) - b.n_rest} stretch(es) "
            f"of collision-free motion, interpolated in time; drift {b.drift_n_per_min:.3g} "
            "N/min (|ΔF| first to last)"
        )
    else:
        how = f"{b.mode}, from {len(b.windows_ns)} rest window(s)"
    out += ["## Compensation (Eq. 33)", ""]
    if a.timeline.clock is not None:
        out.append(f"- {a.timeline.clock.describe()}")
    if a.robot.tool is not None:
        line = f"- tool: {a.robot.tool.note}"
        pay = a.robot.tool.payload_option(a.robot.tool.mass_kg - a.robot.tool.delta_mass_kg)
        if a.robot.tool.applied and pay:
            line += f" (as `--payload {pay}`)"
        out.append(line)
        known = _true_tool(a.scores.truth)
        if known is not None:  # the simulator's tool, which the recorded URDF gives otherwise
            m_true, c_true = known
            off = float(np.linalg.norm(a.robot.tool.com_m - c_true))
            out.append(
                f"  - ground truth: {m_true:.4g} kg, centre of mass {_vec(c_true)} m; mass "
                f"error {100 * (a.robot.tool.mass_kg - m_true) / m_true:+.2f} %, centre "
                f"{off * 1e3:.2f} mm off"
            )
    out += [f"- bias: {how}"]
    for (w0, w1), v in zip(b.windows_ns, b.values, strict=True):
        out.append(
            f"  - [{(w0 - rec.start_ns) * 1e-9:.3f}, {(w1 - rec.start_ns) * 1e-9:.3f}) s: "
            f"F {_vec(v[:3])} N, M {_vec(v[3:])} N·m"
        )
    r = a.compensation.residual
    out += [
        f"- collision-free residual ({r.n_frames} frames): RMS |F| {r.force_rms_n:.4g} N, "
        f"RMS |M| {r.moment_rms_nm:.4g} N·m; per axis F {_vec(r.force_axis_rms_n)} N, "
        f"M {_vec(r.moment_axis_rms_nm)} N·m",
        "",
    ]
    th = a.detection.thresholds
    out += [
        "## Detection",
        "",
        f"- on {th.on_n:.4g} N, off {th.off_n:.4g} N on |F_ext| smoothed over "
        f"{th.smooth_samples} samples; noise (RMS norm, from MAD) {th.noise_n:.4g} N",
    ]
    if th.sustain_samples:
        out.append(
            f"- held contacts: on {th.sustain_on_n:.4g} N, off {th.sustain_off_n:.4g} N on "
            f"|F_ext| averaged over {th.sustain_samples} samples ({th.sustain_s:g} s; noise "
            f"{th.sustain_noise_n:.4g} N) for at least {th.sustain_min_s:g} s: a light push "
            "that lasts, whose swings the short scale sees in part (joined with those parts "
            f"into one event) or not at all (an event when it peaks at {th.sustain_floor_n:.4g} "
            "N or more)"
        )
    out.append("")
    out += ["## Events", ""]
    if len(events):
        cols = (
            "event_id",
            "t_peak_ns",
            "duration_s",
            "peak_force_n",
            "link",
            "px_m",
            "py_m",
            "pz_m",
            "residual_m",
            "r95_m",
            "link_share",
            "runner_up_link",
            "runner_up_share",
            "note",
        )
        out += [
            md_table(cols, events.select(cols).rows()),
            "",
            "r95_m holds 95 % of the probability of every link and surface point the lines "
            "allow; link_share is the chosen link's share of the evidence, runner_up the best "
            "other link (schemas/events.json).",
            "",
        ]
        lines = [e.event_id for e in a.localization.events if e.loc.line_only]
        if lines:
            out += [
                f"Events {', '.join(str(i) for i in lines)}: the force never turned, so the "
                "wrench gives the line of action but not the point along it. Every place "
                "the line enters a link's surface fits it alike; their shares are the "
                "prior's: equal per entry, less where the force lies beyond a 45° friction "
                f"cone (on a mesh, of every face within {NORMAL_REACH_M * 1e3:g} mm of the "
                "point), or where no obstacle has room in front of the point. r95 then holds "
                f"each entry with a share of {LocalizeSettings.entry_share * 100:g} % or more, so "
                "such a contact is localized only when one entry is clearly preferred.",
                "",
            ]
        if a.localization.note:
            out += [a.localization.note, ""]
        out += _long_contacts_section(a)
        out += _tracks_section(a)
    else:
        out += ["No event.", ""]
    if a.scores.score is not None and errors is not None:
        med = a.scores.score.medians()
        n = len(a.scores.score.contacts)
        out += [
            "## Errors against ground truth",
            "",
            f"- contacts found: {a.scores.score.n_found}/{n}; false events: "
            f"{len(a.scores.score.false_events)}; link right: "
            f"{sum(c.link_ok for c in a.scores.score.contacts)}/{n}",
            f"- median position error {med['pos_err_m'] * 1e3:.3f} mm (Euclidean), "
            f"{med['pos_pct']:.3f} % (paper, Eq. 39); median force error "
            f"{med['force_pct']:.3f} % (Eq. 36)",
            "",
        ]
        ecols = (
            "contact_id",
            "link_true",
            "link_est",
            "force_true_n",
            "force_pct",
            "pos_err_m",
            "pos_err_pct",
            "pos_pct_paper",
        )
        out += [md_table(ecols, errors.select(ecols).rows()), ""]
        out += _calibration_section(a)
    if a.robot.identification is not None:
        idf = a.robot.identification
        sf = idf.sessions[0]
        out += [
            "## Identification",
            "",
            f"- {len(idf.fit.beta)} base parameters, {int(idf.fit.excited.sum())} excited by the "
            f"data, on {idf.fit.n_frames} collision-free frames ({idf.rounds} rounds); details "
            "in `robot_identified.md`, model in `robot_identified.urdf`",
            "- collision-free residual RMS, nominal → identified: "
            f"{sf.rms_nominal[0]:.4g} → {sf.rms_identified[0]:.4g} N, "
            f"{sf.rms_nominal[1]:.4g} → {sf.rms_identified[1]:.4g} N·m",
            f"- bias at mid-session {_vec(sf.bias_mid)}, drift {_vec(sf.drift)} per s",
            "",
        ]
    if a.robot.note:
        out += ["## The robot's model", "", a.robot.note, ""]
    if pictures:
        out += ["## Figures", ""]
        for name in pictures:
            out += [f"![{CAPTIONS.get(name, name)}]({name})", ""]
    if a.warnings:
        out += ["## Warnings", ""] + [f"- {w}" for w in a.warnings] + [""]
    timing = ", ".join(f"{k} {v:.3f} s" for k, v in a.timings_s.items())
    how = (
        f"in blocks of {a.timeline.block_s:g} s (the frame table on disk meanwhile); the model, "
        "the "
        f"clock offset and the filters come from {a.timeline.head_text()}"
        if a.timeline.block_s
        else "whole (the session held in memory)"
    )
    out += [
        "## Timing",
        "",
        timing,
        "",
        f"- analyzed {how}; peak memory (RSS) so far {peak_rss_mib():.0f} MiB",
        "",
    ]
    return "\n".join(out)


def peak_rss_mib() -> float:
    """This process' peak resident memory so far, MiB (0 where the system does not say)."""
    try:
        import resource

        kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    except (ImportError, OSError):
        return 0.0
    return kib / 1024 if sys.platform != "darwin" else kib / 2**20


def write_report(
    a: Analysis,
    events: pl.DataFrame,
    errors: pl.DataFrame | None,
    path: Path,
    pictures: list[str] | None = None,
) -> None:
    """Write ``report.md`` atomically."""
    write_text(path, render(a, events, errors, pictures))
