"""The block engine (:mod:`ftlog.engine`) against the whole-session analysis: the same events,
points and frame table on every fixture and on sessions of other rates, cut at random block
lengths; its store and columns against numpy; ``ftlog analyze --block-seconds`` end to end."""

from __future__ import annotations

import argparse
import contextlib
import itertools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest

from ftlog.cli.main import main, memory_size
from ftlog.engine.result import Analysis
from ftlog.engine.run import EngineSettings, analyze_blocks, block_frames
from ftlog.engine.stages import analyze
from ftlog.engine.view import frame_columns, spread_ranges, table_batches
from ftlog.io.recording import JointStream, Recording, WrenchStream
from ftlog.options import AnalyzeOptions
from ftlog.timeline.store import Store
from ftlog.timeline.store import StoreColumn as Column

FIXTURES = Path(__file__).parents[2] / "fixtures"
RNG = np.random.default_rng(20261215)

CASES = [
    ("moving_6dof.mcap", {}),
    ("moving_6dof_err.mcap", {}),  # identified by default, on the head (here: all of it)
    ("moving_6dof_err.mcap", {"identify": False}),
    ("moving_6dof.mcap", {"bias_window_s": (0.2, 1.4)}),  # --bias-window
    ("free_6dof.mcap", {}),
    ("calib_6dof_err.mcap", {}),
    ("wrist_probe.mcap", {}),  # the tool's mass estimated
    ("paper_exp1.mcap", {}),
    ("paper_exp1.mcap", {"method": "paper"}),
    ("paper_exp2_p01.mcap", {}),
]


def _same(whole: Analysis, blocked: Analysis, blocks: Any) -> None:
    """Events, points, tare, levels and every column of the frame table alike (floats within
    1e-9: the blocks' FFTs and running sums round differently in the last bits)."""
    got = blocks.results
    assert [r.event for r in got] == [r.event for r in whole.localization.events]
    for g, w in zip(got, whole.localization.events, strict=True):
        assert g.loc.link == w.loc.link and g.loc.localized == w.loc.localized
        assert g.loc.reason == w.loc.reason or g.loc.localized
        np.testing.assert_allclose(g.loc.p_sensor, w.loc.p_sensor, atol=1e-9, rtol=0)
        np.testing.assert_allclose(g.force, w.force, atol=1e-9, rtol=0)
        assert (g.t_start_ns, g.t_end_ns, g.t_peak_ns) == (w.t_start_ns, w.t_end_ns, w.t_peak_ns)
    assert blocks.bias.windows_ns == whole.compensation.bias.windows_ns
    np.testing.assert_allclose(
        blocks.bias.values, whole.compensation.bias.values, atol=1e-9, rtol=0
    )
    assert blocked.detection.thresholds.on_n == pytest.approx(
        whole.detection.thresholds.on_n, abs=1e-9
    )
    assert blocked.detection.thresholds.sustain_on_n == pytest.approx(
        whole.detection.thresholds.sustain_on_n, abs=1e-9
    )
    assert blocked.compensation.residual.force_rms_n == pytest.approx(
        whole.compensation.residual.force_rms_n, rel=1e-9
    )
    cols: dict[str, list[Any]] = {}
    for batch in table_batches(blocks, blocked.timeline.frames):
        for k, v in batch.items():
            cols.setdefault(k, []).append(np.asarray(v))
    ref = frame_columns(
        whole.timeline.frames,
        whole.compensation.predicted,
        whole.compensation.external,
        whole.detection.in_contact,
    )
    assert list(cols) == list(ref)
    for k, v in ref.items():
        b = np.concatenate(cols[k])
        if v.dtype.kind == "f":
            np.testing.assert_allclose(b, v, atol=1e-9, rtol=1e-12, equal_nan=True, err_msg=k)
        else:
            np.testing.assert_array_equal(b, v, err_msg=k)


@pytest.mark.long
@pytest.mark.parametrize(("name", "options"), CASES)
def test_fixtures_alike_in_random_blocks(name: str, options: dict[str, Any]) -> None:
    path = FIXTURES / name
    opts = AnalyzeOptions(**options)
    block_s = float(RNG.uniform(1.5, 9.0))
    whole = analyze(path, opts)
    blocked, blocks = analyze_blocks(path, opts, EngineSettings(block_s=block_s, head_s=1e4))
    try:
        _same(whole, blocked, blocks)
        assert blocked.timeline.n_frames == len(whole.timeline.frames.t_ns)
        assert blocked.timeline.block_s == block_s
    finally:
        blocks.store.close()


@pytest.fixture(scope="module")
def slow_joints(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """100 Hz wrench, 79 Hz joints without velocities, stamps with jitter."""
    p = tmp_path_factory.mktemp("engine") / "s100.mcap"
    assert (
        main(
            [
                "simulate",
                "moving-6dof",
                "--out",
                str(p),
                "--seed",
                "4",
                "--duration",
                "40",
                "--wrench-hz",
                "100",
                "--joint-hz",
                "79",
                "--no-velocities",
                "--jitter",
                "0.0004",
            ]
        )
        == 0
    )
    return p


@pytest.mark.parametrize("block_s", [1.7, 4.3, 11.0])
def test_other_rates_alike_in_blocks(slow_joints: Path, block_s: float) -> None:
    whole = analyze(slow_joints)
    blocked, blocks = analyze_blocks(slow_joints, None, EngineSettings(block_s=block_s, head_s=1e4))
    try:
        assert whole.localization.events
        _same(whole, blocked, blocks)
    finally:
        blocks.store.close()


def _copy_mcap(src: Path, dsts: list[Path], part: Callable[[str, float], int | None]) -> None:
    """Copy an MCAP with mcap's own reader and writer into ``dsts``: each message into the
    file ``part(topic, seconds after the first message)`` names (None: left out); the
    metadata into the first."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with contextlib.ExitStack() as stack:
        fi = stack.enter_context(open(src, "rb"))
        outs = []
        for d in dsts:
            w = Writer(stack.enter_context(open(d, "wb")), compression=CompressionType.ZSTD)
            w.start(profile="ros2")
            outs.append((w, {}, {}))
        reader = make_reader(fi)
        t0 = None
        for schema, channel, msg in reader.iter_messages(log_time_order=True):
            t0 = msg.log_time if t0 is None else t0
            k = part(channel.topic, (msg.log_time - t0) * 1e-9)
            if k is None:
                continue
            out, schemas, channels = outs[k]
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = out.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = out.register_channel(
                    channel.topic,
                    channel.message_encoding,
                    schemas.get(channel.schema_id, 0),
                    dict(channel.metadata),
                )
            out.add_message(
                channels[channel.id], msg.log_time, msg.data, msg.publish_time, msg.sequence
            )
        for md in reader.iter_metadata():
            outs[0][0].add_metadata(md.name, dict(md.metadata))
        for w, _, _ in outs:
            w.finish()


def _without_joints(src: Path, dst: Path, lo_s: float, hi_s: float) -> None:
    """A copy leaving out the joint states logged ``[lo_s, hi_s)`` after the first message
    (a joint publisher that stopped)."""
    _copy_mcap(
        src, [dst], lambda topic, s: None if topic == "/joint_states" and lo_s <= s < hi_s else 0
    )


def test_joint_gap_longer_than_a_block(tmp_path: Path) -> None:
    """Joint states missing for 9 s, blocks of 2.5 s: blocks without a joint sample keep
    their wrench rows (not valid), as the whole analysis does; everything else alike."""
    src = tmp_path / "gap.mcap"
    _without_joints(FIXTURES / "moving_6dof.mcap", src, 6.0, 15.0)
    whole = analyze(src)
    assert any("gaps longer than" in w for w in whole.warnings)
    blocked, blocks = analyze_blocks(src, None, EngineSettings(block_s=2.5, head_s=1e4))
    try:
        assert blocks.store.n == len(whole.timeline.frames.t_ns)
        assert not blocks.valid[whole.timeline.frames.valid == 0].any()
        _same(whole, blocked, blocks)
    finally:
        blocks.store.close()


def test_a_joint_gap_after_the_head_is_said(tmp_path: Path) -> None:
    """Joint states missing for 9 s after a 3 s head: the frames lost are said for the whole
    session, as the whole analysis says them (the blocks' own counts were dropped, and the
    run ended without a word of it)."""
    src = tmp_path / "gap.mcap"
    _without_joints(FIXTURES / "moving_6dof.mcap", src, 6.0, 15.0)
    whole = analyze(src)
    lost = [w for w in whole.warnings if "wrench samples lie outside" in w]
    assert len(lost) == 1
    blocked, blocks = analyze_blocks(src, None, EngineSettings(block_s=2.5, head_s=3.0))
    blocks.store.close()
    assert lost[0] in blocked.warnings
    assert "/joint_states: 1 gaps longer than 5 periods" in " ".join(blocked.warnings)


def test_head_shorter_than_the_session(slow_joints: Path) -> None:
    """With the choices made on the first 15 s the same contacts are found and localized."""
    whole = analyze(slow_joints)
    blocked, blocks = analyze_blocks(slow_joints, None, EngineSettings(block_s=6.0, head_s=15.0))
    try:
        assert [r.event for r in blocks.results] == [r.event for r in whole.localization.events]
        for g, w in zip(blocks.results, whole.localization.events, strict=True):
            assert g.loc.link == w.loc.link
            if w.loc.localized and g.loc.localized:
                assert np.linalg.norm(g.loc.p_sensor - w.loc.p_sensor) < 2e-3
        assert blocked.timeline.head_s == 15.0
    finally:
        blocks.store.close()


def test_store_and_column_against_numpy(tmp_path: Path) -> None:
    st = Store.create(tmp_path)
    t = np.cumsum(RNG.integers(1, 5, 1000)).astype(np.int64)
    x = RNG.normal(size=(1000, 3))
    for a, b in [(0, 130), (130, 131), (131, 600), (600, 600), (600, 1000)]:
        st.append(t[a:b], {"x": x[a:b]})
    col = Column(st, lambda a, b: st.read("x", a, b))
    idx = RNG.integers(-1000, 1000, 50)
    np.testing.assert_array_equal(col[idx], x[idx])
    np.testing.assert_array_equal(col[7:907:3], x[7:907:3])
    assert col[-1].tolist() == x[-1].tolist() and len(col) == 1000
    tc = Column(st, lambda a, b: st.read("t_ns", a, b))
    probe = np.concatenate((t[[0, 5, 130, 999]], t[[3, 700]] + 1, [-5, t[-1] + 9]))
    for side in ("left", "right"):
        np.testing.assert_array_equal(tc.searchsorted(probe, side), np.searchsorted(t, probe, side))
    st.close()
    assert not st.folder.exists()


def test_spread_against_a_mask() -> None:
    """The view's thinning of event neighbourhoods, range by range, against the per-frame
    mask it replaces: overlapping, nested, touching and empty ranges, any budget."""
    for _ in range(200):
        m = int(RNG.integers(0, 12))
        lo = RNG.integers(0, 5000, m)
        hi = lo + RNG.integers(-3, 800, m)
        most = int(RNG.integers(1, 3000))
        mask = np.zeros(6000, bool)
        for a, b in zip(lo, hi, strict=True):
            mask[a:b] = True
        every = np.flatnonzero(mask)
        k = max(1, -(-every.size // most))
        np.testing.assert_array_equal(spread_ranges(lo, hi, most), every[::k])


def test_block_length_from_the_memory_limit() -> None:
    assert block_frames(1 << 30, 1000.0) == pytest.approx(65.536)
    assert block_frames(64 << 20, 10_000.0) == 5.0  # never under 5 s
    assert block_frames(1 << 40, 50.0) == 600.0  # never over 10 minutes


def test_memory_limit_parsing() -> None:
    assert memory_size("1G") == 1 << 30
    assert memory_size("512MiB") == 512 << 20
    assert memory_size("1.5g") == 3 << 29
    with pytest.raises(argparse.ArgumentTypeError, match=r"^not a size: 'lots' \(e\.g\. 1G"):
        memory_size("lots")
    with pytest.raises(argparse.ArgumentTypeError, match="below the least limit, 64M"):
        memory_size("10M")


def test_cli_in_blocks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``ftlog analyze --block-seconds``: every output, the frame table whole and the same
    as the whole analysis', the report saying how it ran."""
    src = FIXTURES / "moving_6dof.mcap"
    assert main(["analyze", str(src), "--out", str(tmp_path / "w"), "-q"]) == 0
    code = main(["analyze", str(src), "--out", str(tmp_path / "b"), "-q", "--block-seconds", "3"])
    assert code == 0
    err = capsys.readouterr().err
    assert "analyzed in blocks of 3 s" in err
    for f in ("events.csv", "frames.parquet", "report.md", "session.rrd", "errors.csv"):
        assert (tmp_path / "b" / f).stat().st_size > 0
    fw = pl.read_parquet(tmp_path / "w" / "frames.parquet")
    fb = pl.read_parquet(tmp_path / "b" / "frames.parquet")
    assert fw.columns == fb.columns and fw.height == fb.height
    assert (fw["t_ns"] == fb["t_ns"]).all() and (fw["in_contact"] == fb["in_contact"]).all()
    ew = pl.read_csv(tmp_path / "w" / "events.csv")
    eb = pl.read_csv(tmp_path / "b" / "events.csv")
    assert ew["t_start_ns"].to_list() == eb["t_start_ns"].to_list()
    assert ew["link"].to_list() == eb["link"].to_list()
    report = (tmp_path / "b" / "report.md").read_text()
    assert "analyzed in blocks of 3 s" in report and "peak memory (RSS)" in report
    assert "analyzed whole" in (tmp_path / "w" / "report.md").read_text()


@pytest.mark.parametrize("block_s", [3.0, None], ids=["blocks", "whole"])
def test_failure_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, block_s: float | None
) -> None:
    """An analysis that fails while its frame table is being written (localization, here)
    leaves no frame table and no blocks on disk, in blocks and whole."""
    import tempfile

    import ftlog.engine.localize as localize
    from ftlog.errors import AnalysisError
    from ftlog.export.session import analyze_to

    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))

    def fail(*_a: Any, **_k: Any) -> Any:
        raise AnalysisError("localization failed")

    monkeypatch.setattr(localize, "localize_checked", fail)
    out = tmp_path / "out"
    with pytest.raises(AnalysisError, match="localization failed"):
        analyze_to(FIXTURES / "moving_6dof.mcap", out, engine=EngineSettings(block_s=block_s))
    assert list(out.iterdir()) == []  # nor a temporary file of it
    assert list(scratch.iterdir()) == []


def test_cli_refuses_a_bad_limit(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["analyze", str(FIXTURES / "moving_6dof.mcap"), "--memory-limit", "x"])
    assert exc.value.code == 2
    assert "not a size: 'x'" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["ros1", "ros2"])
def test_bags_alike_in_blocks(tmp_path: Path, kind: str) -> None:
    """Bags written by rosbags' own writers stream through the engine as MCAP does."""
    from tests.formats import load, write_rosbag1, write_rosbag2

    msgs = load(FIXTURES / "moving_6dof.mcap")
    p = (
        write_rosbag1(msgs, tmp_path / "s.bag", "")
        if kind == "ros1"
        else write_rosbag2(msgs, tmp_path / "s2", "sqlite3")
    )
    whole = analyze(p)
    blocked, blocks = analyze_blocks(p, None, EngineSettings(block_s=3.3, head_s=1e4))
    try:
        _same(whole, blocked, blocks)
    finally:
        blocks.store.close()


#: the variety's cases that take longest (a coarse encoder, a drifting minute, 50 Hz and
#: 5 kHz): long end-to-end runs, CI's (-m long)
_LONG_VARIETY = [
    ["--encoder-bits", "13"],
    ["--motion", "continuous", "--drift-scale", "30"],
    ["--wrench-hz", "50", "--joint-hz", "20", "--no-velocities"],
    ["--wrench-hz", "5000", "--joint-hz", "1000", "--joint-noise", "2e-5"],
]


def _long_where(cases: list[tuple[list[str], dict[str, Any]]]) -> list[Any]:
    """The cases, those of :data:`_LONG_VARIETY` marked long."""
    return [pytest.param(*c, marks=pytest.mark.long) if c[0] in _LONG_VARIETY else c for c in cases]


@pytest.mark.parametrize(
    ("extra", "options"),
    _long_where(
        [
            (["--layout", "unstamped-wrench"], {"sensor_frame": "ft_sensor"}),
            (["--layout", "two-wrench-topics"], {"wrench_topic": "/ft_sensor/wrench"}),
            (
                ["--wrench-hz", "50", "--joint-hz", "20", "--no-velocities"],
                {"bias_window_s": (0.2, 1.4)},
            ),
        ]
        + [
            (x, {})
            for x in [
                ["--layout", "split-publishers"],  # two joint time lines, each its own grid anchor
                ["--layout", "empty-names"],
                ["--layout", "shuffled-names"],
                ["--layout", "tf-frame"],  # the wrench's frame only in TF: re-expressed per block
                ["--wrench-hz", "50", "--joint-hz", "20", "--no-velocities"],
                ["--wrench-hz", "5000", "--joint-hz", "1000", "--joint-noise", "2e-5"],
                ["--motion", "continuous", "--drift-scale", "30"],  # no rest after the start
                ["--no-turn", "1"],
                ["--encoder-bits", "13"],  # a coarse encoder: the head's filters say so
                ["--layout", "reaction-wrench"],  # the head's convention, applied to every block
                ["--layout", "moments-in-nmm"],
                ["--layout", "zero-velocities"],  # the head's answer: differentiated in every block
                ["--layout", "joint-state-publisher"],
                ["--layout", "joint-state-publisher-fast"],
                # point-to-point moves: each block finds the acceleration steps the whole does
                ["--motion", "ptp", "--joint-noise", "2e-5"],
            ]
        ]
    ),
    ids=lambda x: "_".join(x).strip("-") if isinstance(x, list) else "",
)
def test_variety_alike_in_blocks(tmp_path: Path, extra: list[str], options: dict[str, Any]) -> None:
    p = tmp_path / "s.mcap"
    # 14 s: three contacts, the second across the edge of the blocks at 6.6 s
    args = ["simulate", "moving-6dof", "--out", str(p), "--seed", "6", "--duration", "14"]
    assert main(args + extra) == 0
    opts = AnalyzeOptions(**options)
    whole = analyze(p, opts)
    blocked, blocks = analyze_blocks(p, opts, EngineSettings(block_s=3.3, head_s=1e4))
    try:
        assert whole.localization.events
        _same(whole, blocked, blocks)
    finally:
        blocks.store.close()


def test_light_pushes_alike_in_blocks(tmp_path: Path) -> None:
    """Light pushes at 100 Hz that only the sustained scale finds whole (the force averaged
    over 0.1 s, its runs carried across the blocks like the short scale's)."""
    p = tmp_path / "s.mcap"
    args = ["simulate", "light-push", "--out", str(p), "--seed", "41", "--duration", "24"]
    assert main([*args, "--wrench-hz", "100", "--joint-hz", "79", "--no-velocities"]) == 0
    whole = analyze(p)
    blocked, blocks = analyze_blocks(p, None, EngineSettings(block_s=2.9, head_s=1e4))
    try:
        assert len(whole.localization.events) == 3
        _same(whole, blocked, blocks)
    finally:
        blocks.store.close()


def test_a_republishing_driver_alike_in_blocks(tmp_path: Path) -> None:
    """Joint states at 79 Hz over a 40 Hz controller (every update about twice): each block
    drops the repeats and puts the updates on the controller's clock as the whole analysis
    does, with the session's period."""
    p = tmp_path / "s.mcap"
    args = ["simulate", "moving-6dof", "--out", str(p), "--seed", "5", "--duration", "20"]
    rates = ["--wrench-hz", "100", "--joint-hz", "79", "--joint-update-hz", "40"]
    assert main([*args, *rates, "--no-velocities"]) == 0
    whole = analyze(p)
    blocked, blocks = analyze_blocks(p, None, EngineSettings(block_s=2.9, head_s=1e4))
    try:
        assert whole.scores.score is not None and whole.scores.score.n_found == len(
            whole.scores.score.contacts
        )
        assert not whole.scores.score.false_events
        assert any("republished by the driver" in s for s in whole.timeline.frames.sources)
        _same(whole, blocked, blocks)
    finally:
        blocks.store.close()


def test_continuous_joints_reported_wrapped_alike_in_blocks(tmp_path: Path) -> None:
    """Two continuous joints reported modulo a turn, passing the wrap both ways: every block
    unwraps them onto the turns the block before left them on (the frame table's positions
    as the whole analysis gives them, not a turn apart)."""
    p = tmp_path / "s.mcap"
    args = ["simulate", "moving-6dof", "--out", str(p), "--seed", "5", "--duration", "16"]
    assert main([*args, "--layout", "wrapped-continuous"]) == 0
    whole = analyze(p)
    blocked, blocks = analyze_blocks(p, None, EngineSettings(block_s=2.3, head_s=1e4))
    try:
        assert whole.recording.unwrapped.keys() == {"shoulder_pan_joint", "wrist_3_joint"}
        assert blocked.recording.unwrapped == whole.recording.unwrapped
        assert whole.scores.score is not None and not whole.scores.score.false_events
        _same(whole, blocked, blocks)
    finally:
        blocks.store.close()


SPLITS: dict[str, Callable[[str, float], int | None]] = {
    # a recorder splitting by duration: three files one after the other
    "in-time": lambda _topic, s: min(int(s // 7.0), 2),
    # two recorders side by side: the wrench in one file, the rest in another
    "by-topic": lambda topic, _s: 0 if "wrench" in topic else 1,
}


@pytest.mark.parametrize("how", sorted(SPLITS))
def test_a_session_in_several_files_alike_in_blocks(tmp_path: Path, how: str) -> None:
    """A session recorded into several MCAP files (written by mcap's own writer), given as
    their folder: the blocks read them merged by log time, and find what the whole analysis
    of the files finds, which is what the unsplit recording gives."""
    src = FIXTURES / "moving_6dof.mcap"
    folder = tmp_path / how
    folder.mkdir()
    n = 3 if how == "in-time" else 2
    _copy_mcap(src, [folder / f"part_{k}.mcap" for k in range(n)], SPLITS[how])
    one = analyze(src)
    whole = analyze(folder)
    assert [r.event for r in whole.localization.events] == [
        r.event for r in one.localization.events
    ]
    blocked, blocks = analyze_blocks(folder, None, EngineSettings(block_s=2.5, head_s=1e4))
    try:
        _same(whole, blocked, blocks)
        assert blocked.recording.path == whole.recording.path
        assert blocked.recording.format == whole.recording.format == "mcap-ros2"
        assert blocked.scores.truth == whole.scores.truth and blocked.scores.score is not None
    finally:
        blocks.store.close()


def test_split_files_are_opened_as_the_merge_reaches_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Six files one after the other: at most two are read at once (the one the merge is
    in and the next, from its first log time); files side by side are read together."""
    import ftlog.engine.source as source

    src = FIXTURES / "moving_6dof.mcap"
    files = [tmp_path / f"t{k}.mcap" for k in range(6)]
    _copy_mcap(src, files, lambda _t, s: min(int(s // 3.5), 5))
    side = [tmp_path / "w.mcap", tmp_path / "j.mcap"]
    _copy_mcap(src, side, SPLITS["by-topic"])
    real = source.items
    open_now, most = [0], [0]

    def counted(path: Path) -> Any:
        open_now[0] += 1
        most[0] = max(most[0], open_now[0])
        try:
            yield from real(path)
        finally:
            open_now[0] -= 1

    monkeypatch.setattr(source, "items", counted)
    got = list(source.session_items(files))
    assert most[0] <= 2 and open_now[0] == 0
    end = got[-1]
    assert isinstance(end, source.End) and end.fmt == "mcap-ros2" and end.metadata
    stamps = [int(x.log_ns.min()) for x in got[:-1] if len(x.log_ns)]  # type: ignore[union-attr]
    assert stamps == sorted(stamps)
    most[0] = 0
    list(source.session_items(side))
    assert most[0] == 2


def test_first_log_time_against_the_readers(tmp_path: Path) -> None:
    """:func:`first_log_ns` from a file's first records against mcap's and rosbags' own
    readers; a file it cannot tell is opened with the first."""
    from mcap.reader import make_reader

    from ftlog.engine.source import first_log_ns
    from tests.formats import load, write_rosbag1, write_rosbag2

    src = FIXTURES / "moving_6dof.mcap"
    with open(src, "rb") as fh:
        want = min(m.log_time for _, _, m in make_reader(fh).iter_messages())
    assert first_log_ns(src) == want
    msgs = load(src, until_ns=want + 2_000_000_000)[5:]
    bag1 = write_rosbag1(msgs, tmp_path / "s.bag", "")
    bag2 = write_rosbag2(msgs, tmp_path / "s2", "sqlite3")
    assert first_log_ns(bag1) == first_log_ns(bag2) == msgs[0][2]
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    assert first_log_ns(junk) is None


def test_cli_a_folder_of_files_in_blocks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``ftlog analyze FOLDER`` of split files goes to the blocks when it would not fit the
    memory limit (here: forced small), with every output."""
    folder = tmp_path / "split"
    folder.mkdir()
    _copy_mcap(
        FIXTURES / "moving_6dof.mcap",
        [folder / f"p{k}.mcap" for k in range(3)],
        SPLITS["in-time"],
    )
    out = tmp_path / "out"
    assert main(["analyze", str(folder), "--out", str(out), "-q", "--memory-limit", "64M"]) in (
        0,
        3,
    )
    assert "analyzed in blocks of" in capsys.readouterr().err
    ev = pl.read_csv(out / "events.csv")
    assert len(ev) == len(analyze(FIXTURES / "moving_6dof.mcap").localization.events)
    assert pl.read_parquet(out / "frames.parquet").height > 0


def test_split_ros1_bags_alike_in_blocks(tmp_path: Path) -> None:
    """A folder of ROS 1 bags split in time (rosbag's ``--split``), written by rosbags' own
    writer: merged and streamed in blocks, alike to the whole analysis of the folder."""
    from tests.formats import load, write_rosbag1

    msgs = load(FIXTURES / "moving_6dof.mcap")
    cut = msgs[0][2] + 8_000_000_000
    folder = tmp_path / "bags"
    folder.mkdir()
    write_rosbag1([m for m in msgs if m[2] < cut], folder / "s_0.bag", "")
    write_rosbag1([m for m in msgs if m[2] >= cut], folder / "s_1.bag", "lz4")
    whole = analyze(folder)
    assert whole.localization.events and whole.recording.format == "ros1-bag"
    blocked, blocks = analyze_blocks(folder, None, EngineSettings(block_s=3.1, head_s=1e4))
    try:
        _same(whole, blocked, blocks)
        assert blocked.recording.format == "ros1-bag"
    finally:
        blocks.store.close()


@pytest.fixture(scope="module")
def late_start(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A session whose robot rests for its first 15 s, contacts on the still robot and after."""
    from ftlog.sim.scenarios import run_scenario

    p = tmp_path_factory.mktemp("late") / "late.mcap"
    run_scenario("moving-6dof", p, seed=5, duration_s=45.0, motion="late")
    return p


def test_a_still_start_moves_the_head(late_start: Path) -> None:
    """A head inside the still start chose its filters on a still robot (the collision-free
    moment residual was 25× the whole analysis', most points lost). The head is taken where
    the robot moves: the analysis is the whole one's, and says where its head was."""
    whole = analyze(late_start)
    blocked, blocks = analyze_blocks(late_start, None, EngineSettings(block_s=4.0, head_s=8.0))
    try:
        assert 13.0 < blocked.timeline.head_from_s < 15.0
        assert (
            "8 s from 1" in blocked.timeline.head_text()
            and "still before" in blocked.timeline.head_text()
        )
        assert [r.event for r in blocks.results] == [r.event for r in whole.localization.events]
        assert sum(r.loc.localized for r in blocks.results) >= sum(
            r.loc.localized for r in whole.localization.events
        )
        assert (
            blocked.compensation.residual.moment_rms_nm
            < 1.1 * whole.compensation.residual.moment_rms_nm
        )
        assert (
            blocked.compensation.residual.force_rms_n
            < 1.02 * whole.compensation.residual.force_rms_n
        )
        assert not any("still robot" in w for w in blocked.warnings)
    finally:
        blocks.store.close()


def test_a_head_with_no_motion_in_reach_is_said(late_start: Path) -> None:
    """When the memory limit lets the reading look ahead less far than the motion starts,
    the head stays at the start, and a warning says what it was chosen on."""
    blocked, blocks = analyze_blocks(
        late_start, None, EngineSettings(block_s=4.0, head_s=3.0, memory_limit=2 << 20)
    )
    try:
        assert blocked.timeline.head_from_s == 0.0
        assert any("chosen on a still robot" in w for w in blocked.warnings)
    finally:
        blocks.store.close()


def test_moving_seconds_against_a_loop() -> None:
    from ftlog.engine.run import MOTION_RANGE, moving_seconds

    rng = np.random.default_rng(3)
    t = np.sort(rng.integers(0, 20_000_000_000, 3000)).astype(np.int64)
    q = rng.normal(0, 2e-5, (3000, 3))
    q[(t > 7_300_000_000) & (t < 9_100_000_000), 1] += 0.01  # a step: seconds 7 and 9 move
    q[5, 2] = np.nan
    sec = (t - t[0]) // 1_000_000_000
    want = [
        k
        for k in np.unique(sec)
        if (np.nanmax(q[sec == k], axis=0) - np.nanmin(q[sec == k], axis=0) > MOTION_RANGE).any()
    ]
    got, at = moving_seconds(t, q)
    assert got == len(want) == 2
    assert at == t[0] + want[0] * 1_000_000_000
    assert moving_seconds(t, q * 0.0) == (0.0, None)


def test_spread_sample_against_slices() -> None:
    """Windows of 2 s every 2 s, at most four: offered 100 s in blocks of 3.7 s, they thin
    to every 32 s (0, 32, 64, 96) and each holds exactly the streams' rows inside it; never
    more than four are held."""
    from ftlog.engine.sample import SpreadSample

    t_w = np.arange(0, 100_000_000_000, 10_000_000, dtype=np.int64)  # 100 Hz
    t_j = np.arange(3_000_000, 100_000_000_000, 12_500_000, dtype=np.int64)  # 80 Hz
    rng = np.random.default_rng(0)
    w, q = rng.normal(size=(len(t_w), 6)), rng.normal(size=(len(t_j), 2))
    rec = Recording(
        "x",
        "mcap",
        [],
        WrenchStream("/w", "ft", t_w, w),
        JointStream("/j", t_j, ["b", "a"], q, q * 0.5),
    )
    sample = SpreadSample(0, 2.0, 4, ["a", "b"])
    edges = np.arange(0, 100e9 + 3.7e9, 3.7e9).astype(np.int64)
    for lo, hi in itertools.pairwise(edges):
        sample.offer(rec, int(lo), int(hi))
        assert len(sample.pieces) <= 4
    assert sample.spacing_s == 32.0
    got = sample.recordings(rec)
    assert [int(r.wrench.t_ns[0]) for r in got] == [
        0,
        32_000_000_000,
        64_000_000_000,
        96_000_000_000,
    ]
    for r in got:
        a = int(r.wrench.t_ns[0])
        sel = (t_w >= a) & (t_w < a + 2_000_000_000)
        np.testing.assert_array_equal(r.wrench.wrench, w[sel])
        jsel = (t_j >= a) & (t_j < a + 2_000_000_000)
        np.testing.assert_array_equal(r.joints.t_ns, t_j[jsel])
        np.testing.assert_array_equal(r.joints.position, q[jsel][:, ::-1])  # model order


@pytest.fixture(scope="module")
def wrong_urdf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """40 s by a UR5 whose masses and centres of mass differ from its URDF's (5 %, 5 mm)."""
    from ftlog.sim.scenarios import run_scenario

    p = tmp_path_factory.mktemp("spread") / "e40.mcap"
    run_scenario("moving-6dof", p, seed=6, duration_s=40.0, mass_error=0.05, com_error_m=0.005)
    return p


@pytest.mark.long
def test_a_robot_identified_on_its_head_is_identified_again_on_a_spread_sample(
    wrong_urdf: Path,
) -> None:
    """The default identifies a robot whose URDF is off; in blocks it did so on the head
    alone (8 s here), whose motion excites the parameters poorly: the moment residual was
    2.9× the whole analysis' and two contacts were lost. Identified again on windows spread
    over the session (4 s every 16 s), the residual is within 15 % of the whole's and every
    contact the whole analysis localizes is localized."""
    whole = analyze(wrong_urdf)
    assert whole.robot.identification is not None
    runs = {}
    for sample_s in (0.0, 16.0):
        st = EngineSettings(block_s=5.0, head_s=8.0, sample_s=sample_s, sample_window_s=4.0)
        blocked, blocks = analyze_blocks(wrong_urdf, None, st)
        blocks.store.close()
        runs[sample_s] = (blocked, sum(r.loc.localized for r in blocks.results))
    head_only, spread = runs[0.0][0], runs[16.0][0]
    assert (
        head_only.robot.identification is not None
        and len(head_only.robot.identification.sessions) == 1
    )
    assert spread.robot.identification is not None
    assert [s.name for s in spread.robot.identification.sessions] == [
        "window at 0 s",
        "window at 16 s",
        "window at 32 s",
    ]
    assert spread.robot.note is not None and "spread over the session" in spread.robot.note
    m_whole = whole.compensation.residual.moment_rms_nm
    assert (
        spread.compensation.residual.moment_rms_nm
        <= 1.15 * m_whole
        < head_only.compensation.residual.moment_rms_nm
    )
    assert runs[16.0][1] >= sum(e.loc.localized for e in whole.localization.events) > runs[0.0][1]


@pytest.mark.long
def test_a_spread_window_the_joints_left_is_skipped(wrong_urdf: Path, tmp_path: Path) -> None:
    """The joint publisher stopped over the second window (15–21 s): the robot is identified
    on the other two, and the gap is said as it is without a spread sample."""
    gap = tmp_path / "gap.mcap"
    _without_joints(wrong_urdf, gap, 15.0, 21.0)
    st = EngineSettings(block_s=5.0, head_s=8.0, sample_s=16.0, sample_window_s=4.0)
    blocked, blocks = analyze_blocks(gap, None, st)
    blocks.store.close()
    assert blocked.robot.identification is not None
    assert [s.name for s in blocked.robot.identification.sessions] == [
        "window at 0 s",
        "window at 32 s",
    ]
    assert any("gaps longer than" in w or "not analyzed" in w for w in blocked.warnings)
