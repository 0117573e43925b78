"""session.rrd: ftlog's native encoding against rerun's own Python SDK, call by call.

The oracle: the same analysis logged through ``rerun`` (its generated archetypes and
``send_columns``) and through :class:`ftlog.export.rerun_native.NativeSink`; every call that
reaches rerun's native module is captured, and the two sequences must be equal — entity,
static or time, component descriptors and Arrow arrays (types with their nullability
included). What reaches the native module is all the recording holds.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ftlog.engine.stages import analyze
from ftlog.export.rrd import write_rrd
from tests.conftest import ROOT

rr = pytest.importorskip("rerun")
import rerun_bindings  # noqa: E402

CAPTURED = ("send_arrow_chunk", "log_arrow_msg", "set_time_timestamp_nanos_since_epoch")
#: the entities of the default blueprint (a stream of its own, checked in
#: test_blueprint_is_the_sdks)
BLUEPRINT = ("view/", "container/", "viewport", "blueprint_panel", "selection_panel")


class SdkSink:
    """write_rrd's sink through rerun's Python SDK."""

    def __init__(self, recording_id: str, path: Path) -> None:
        self.rec = rr.RecordingStream("ftlog", recording_id=recording_id)
        self.rec.save(path)

    def _ts(self, t_ns: np.ndarray) -> Any:
        return rr.TimeColumn("time", timestamp=np.asarray(t_ns).astype("datetime64[ns]"))

    def series_names(self, entity: str, names: Sequence[str]) -> None:
        rr.log(entity, rr.SeriesLines(names=list(names)), static=True, recording=self.rec)

    def scalars(self, entity: str, t_ns: np.ndarray, values: np.ndarray) -> None:
        rr.send_columns(
            entity,
            indexes=[self._ts(t_ns)],
            columns=rr.Scalars.columns(scalars=values),
            recording=self.rec,
        )

    def transforms(self, entity: str, t_ns: np.ndarray, translation: Any, quat_xyzw: Any) -> None:
        rr.send_columns(
            entity,
            indexes=[self._ts(t_ns)],
            columns=rr.Transform3D.columns(translation=translation, quaternion=quat_xyzw),
            recording=self.rec,
        )

    def text_log(self, entity: str, t_ns: np.ndarray, texts: Sequence[str], level: str) -> None:
        rr.send_columns(
            entity,
            indexes=[self._ts(t_ns)],
            columns=rr.TextLog.columns(text=texts, level=[level] * len(texts)),
            recording=self.rec,
        )

    def _at(self, t_ns: int | None) -> bool:
        if t_ns is not None:
            rr.set_time("time", timestamp=np.datetime64(int(t_ns), "ns"), recording=self.rec)
        return t_ns is None

    def line_strips(
        self,
        entity: str,
        segments: Sequence[np.ndarray],
        radius: float,
        t_ns: int | None = None,
        color: Any = None,
    ) -> None:
        static = self._at(t_ns)
        arch = rr.LineStrips3D(segments, radii=radius, colors=None if color is None else [color])
        rr.log(entity, arch, static=static, recording=self.rec)

    def box(self, entity: str, center: Any, half_size: Any, quat_xyzw: Any) -> None:
        arch = rr.Boxes3D(centers=[center], half_sizes=[half_size], quaternions=[quat_xyzw])
        rr.log(entity, arch, static=True, recording=self.rec)

    def ellipsoid(
        self, entity: str, center: Any, half_sizes: Any, t_ns: int | None = None, color: Any = None
    ) -> None:
        static = self._at(t_ns)
        arch = rr.Ellipsoids3D(
            centers=[center], half_sizes=[half_sizes], colors=None if color is None else [color]
        )
        rr.log(entity, arch, static=static, recording=self.rec)

    def cylinder(self, entity: str, length: float, radius: float, center: Any, quat: Any) -> None:
        arch = rr.Cylinders3D(
            lengths=[length], radii=[radius], centers=[center], quaternions=[quat]
        )
        rr.log(entity, arch, static=True, recording=self.rec)

    def mesh(self, entity: str, vertices: Any, index: Any, normals: Any, color: Any) -> None:
        arch = rr.Mesh3D(
            vertex_positions=vertices,
            triangle_indices=index,
            vertex_normals=normals,
            albedo_factor=list(color),
        )
        rr.log(entity, arch, static=True, recording=self.rec)

    def arrow(
        self,
        entity: str,
        t_ns: int,
        origin: Any,
        vector: Any,
        label: str | None,
        color: Any,
        radius: float,
    ) -> None:
        self._at(t_ns)
        arch = rr.Arrows3D(
            origins=[origin],
            vectors=[vector],
            radii=radius,
            labels=None if label is None else [label],
            colors=[color],
        )
        rr.log(entity, arch, recording=self.rec)

    def points(self, entity: str, t_ns: int, positions: Any, radius: float, color: Any) -> None:
        self._at(t_ns)
        arch = rr.Points3D(positions, radii=radius, colors=[color])
        rr.log(entity, arch, recording=self.rec)

    def clear(self, entity: str, archetype: str, t_ns: int) -> None:
        self._at(t_ns)
        rr.log(entity, getattr(rr, archetype).cleared(), recording=self.rec)

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()


def _descr(d: Any) -> tuple[str, str | None, str | None]:
    return (d.component, d.archetype, d.component_type)


def _normal(name: str, args: tuple[Any, ...], kw: dict[str, Any]) -> tuple[Any, ...]:
    if name == "set_time_timestamp_nanos_since_epoch":
        return (name, args[0], int(args[1]))
    comps = {_descr(d): arr for d, arr in kw["components"].items()}
    times = kw.get("timelines", {})
    return (name, args[0], kw.get("static_"), times, comps)


@pytest.fixture
def capture(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[tuple[Any, ...]]]:
    calls: list[tuple[Any, ...]] = []
    for name in CAPTURED:
        real = getattr(rerun_bindings, name)

        def spy(*args: Any, _real: Any = real, _name: str = name, **kw: Any) -> Any:
            calls.append(_normal(_name, args, kw))
            return _real(*args, **kw)

        monkeypatch.setattr(rerun_bindings, name, spy)
    yield calls


def _equal(a: tuple[Any, ...], b: tuple[Any, ...]) -> None:
    assert a[:3] == b[:3]
    if a[0] == "set_time_timestamp_nanos_since_epoch":
        return
    for key in ("timelines", "components"):
        da, db = (a[3], b[3]) if key == "timelines" else (a[4], b[4])
        assert da.keys() == db.keys(), (a[1], key)
        for k in da:
            assert da[k].type == db[k].type, (a[1], k, da[k].type, db[k].type)
            assert da[k].equals(db[k]), (a[1], k)


@pytest.mark.parametrize("fixture", ["moving_6dof", "wrist_probe", "paper_exp2_p01", "meshes"])
def test_native_recording_equals_rerun_sdk(
    fixture: str, tmp_path: Path, capture: list[tuple[Any, ...]]
) -> None:
    if fixture == "meshes":  # the UR5 with its collision meshes, and runner-up arrows
        from ftlog.options import AnalyzeOptions

        a = analyze(
            ROOT / "fixtures" / "moving_6dof.mcap",
            AnalyzeOptions(package_paths=[ROOT / "tests" / "data"]),
        )
    else:
        a = analyze(ROOT / "fixtures" / f"{fixture}.mcap")
    assert a.localization.events
    write_rrd(a, tmp_path / "sdk.rrd", sink=SdkSink)
    sdk = list(capture)
    capture.clear()
    write_rrd(a, tmp_path / "native.rrd")
    # the default blueprint's calls (a stream of their own) are checked against the SDK's
    # in test_blueprint_is_the_sdks
    native = [c for c in capture if not str(c[1]).startswith(BLUEPRINT)]
    assert len(native) == len(sdk) > 10
    for x, y in zip(native, sdk, strict=True):
        _equal(x, y)
    # what the fixture exercises: every kind of entity write_rrd logs
    kinds = {(c[0], next(iter(c[4]))[1]) for c in native if c[0] != CAPTURED[2]}
    assert len(kinds) >= 6
    if fixture == "meshes":
        assert ("log_arrow_msg", "rerun.archetypes.Mesh3D") in kinds
    # both detection scales with their levels
    logged = {str(c[1]) for c in native}
    for entity in ("external/norm", "external/held", "threshold/held_on", "threshold/off"):
        assert f"wrench/{entity}" in logged, entity
    assert (tmp_path / "native.rrd").stat().st_size > 1000


def test_every_archetype_field_equals_rerun_sdk() -> None:
    """Each encoder against the archetype rerun's SDK builds from the same values (spheres
    included, which no bundled robot has)."""
    from ftlog.export import rerun_native as rn

    rng = np.random.default_rng(0)
    c, h, q = rng.normal(size=3), rng.uniform(0.1, 1, 3), rng.normal(size=4)
    segs = [rng.normal(size=(2, 3)), rng.normal(size=(5, 3))]
    cases = {
        "Boxes3D": (
            rr.Boxes3D(centers=[c], half_sizes=[h], quaternions=[q]),
            {"centers": rn.vec([c]), "half_sizes": rn.vec([h]), "quaternions": rn.vec([q], 4)},
        ),
        "Ellipsoids3D": (
            rr.Ellipsoids3D(centers=[c], half_sizes=[h]),
            {"centers": rn.vec([c]), "half_sizes": rn.vec([h])},
        ),
        "Cylinders3D": (
            rr.Cylinders3D(lengths=[0.3], radii=[0.05], centers=[c], quaternions=[q]),
            {
                "lengths": rn.floats([0.3]),
                "radii": rn.floats([0.05]),
                "centers": rn.vec([c]),
                "quaternions": rn.vec([q], 4),
            },
        ),
        "Arrows3D": (
            rr.Arrows3D(origins=[c], vectors=[h], labels=["12 N"]),
            {
                "origins": rn.vec([c]),
                "vectors": rn.vec([h]),
                "labels": rn.pa.array(["12 N"], rn.pa.string()),
            },
        ),
        "LineStrips3D": (
            rr.LineStrips3D(segs, radii=0.002, colors=[(255, 127, 0, 255)]),
            {
                "strips": rn.strips(segs),
                "radii": rn.floats([0.002]),
                "colors": rn.rgba((255, 127, 0, 255)),
            },
        ),
        "Points3D": (
            rr.Points3D(segs[1], radii=0.008, colors=[(152, 0, 67, 255)]),
            {
                "positions": rn.vec(segs[1]),
                "radii": rn.floats([0.008]),
                "colors": rn.rgba((152, 0, 67, 255)),
            },
        ),
        "Mesh3D": (
            rr.Mesh3D(
                vertex_positions=segs[1][:3],
                triangle_indices=[[0, 1, 2]],
                vertex_normals=segs[1][2:5],
                albedo_factor=[170, 176, 186, 255],
            ),
            {
                "vertex_positions": rn.vec(segs[1][:3]),
                "triangle_indices": rn.triangles(np.array([[0, 1, 2]])),
                "vertex_normals": rn.vec(segs[1][2:5]),
                "albedo_factor": rn.rgba((170, 176, 186, 255)),
            },
        ),
    }
    for arch, (sdk, ours) in cases.items():
        batches = {b.component_descriptor().component: b for b in sdk.as_component_batches()}
        assert set(batches) == {f"{arch}:{f}" for f in ours}
        for f, arr in ours.items():
            b = batches[f"{arch}:{f}"]
            d = b.component_descriptor()
            assert d.component_type == f"rerun.components.{rn.COMPONENT_TYPES[arch, f]}"
            assert b.as_arrow_array().type == arr.type and b.as_arrow_array().equals(arr), f


def test_cleared_is_the_sdks() -> None:
    """What NativeSink.clear logs is, field for field, what the SDK's ``cleared()`` does."""
    from ftlog.export import rerun_native as rn

    for arch, spec in rn.CLEARED.items():
        batches = {
            b.component_descriptor().component: b
            for b in getattr(rr, arch).cleared().as_component_batches()
        }
        assert set(batches) == {f"{arch}:{name}" for name, _, _ in spec}
        for name, ctype, typ in spec:
            b = batches[f"{arch}:{name}"]
            assert b.component_descriptor().component_type == f"rerun.components.{ctype}"
            assert b.as_arrow_array().type == typ and len(b.as_arrow_array()) == 0, name


def _sdk_blueprint_calls() -> list[tuple[str, dict[tuple[str, str, str], list[object]]]]:
    """What rerun's SDK logs for ftlog's layout, built with rerun.blueprint."""
    import rerun.blueprint as rrb
    import rerun_bindings

    from ftlog.export.rerun_native import VIEWS

    calls: list[tuple[str, dict[tuple[str, str, str], list[object]]]] = []
    orig = rerun_bindings.log_arrow_msg

    def spy(entity, components, static_, recording=None):  # type: ignore[no-untyped-def]
        calls.append(
            (
                entity,
                {
                    (str(k), k.archetype, k.component_type): (v.type, v.to_pylist())
                    for k, v in components.items()
                },
            )
        )

    kinds = {"3D": rrb.Spatial3DView, "TimeSeries": rrb.TimeSeriesView, "TextLog": rrb.TextLogView}
    views = [kinds[c](name=n, origin=o, contents=list(q)) for n, c, o, q in VIEWS]
    from ftlog.export.rerun_native import COLLAPSED, PANELS

    assert [p for p, _ in PANELS] == ["blueprint_panel", "selection_panel"]
    assert all(state == COLLAPSED for _, state in PANELS)
    bp = rrb.Blueprint(
        rrb.Horizontal(views[0], rrb.Vertical(*views[1:]), column_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )
    rerun_bindings.log_arrow_msg = spy
    try:
        rrb.api.create_in_memory_blueprint(application_id="ftlog", blueprint=bp)
    finally:
        rerun_bindings.log_arrow_msg = orig
    return calls  # type: ignore[return-value]


def _canonical(calls: list[tuple[str, dict[tuple[str, str, str], object]]]) -> list[object]:
    """The calls with every uuid replaced by the order it first appears in."""
    import re as _re

    ids: dict[str, str] = {}

    def sub(text: str) -> str:
        return _re.sub(
            r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}",
            lambda m: ids.setdefault(m.group(0), f"#{len(ids)}"),
            text,
        )

    out: list[object] = []
    for entity, fields in calls:
        row = [sub(entity)]
        for key in sorted(fields):
            typ, values = fields[key]  # type: ignore[misc]
            if key[0] == "ViewportBlueprint:root_container":
                import uuid as _uuid

                values = [sub(str(_uuid.UUID(bytes=bytes(v)))) for v in values]
            else:
                values = [sub(v) if isinstance(v, str) else v for v in values]
            row.append((key, str(typ), values))
        out.append(row)
    return out


def test_blueprint_is_the_sdks() -> None:
    """ftlog's default blueprint, logged through rerun's native module, is call for call
    what rerun.blueprint logs for the same layout (uuids aside)."""
    from ftlog.export.rerun_native import blueprint_calls

    ours = [
        (e, {k: (v.type, v.to_pylist()) for k, v in fields.items()})
        for e, fields in blueprint_calls()
    ]
    assert _canonical(ours) == _canonical(_sdk_blueprint_calls())  # type: ignore[arg-type]


def test_the_recording_opens_with_its_blueprint(tmp_path: Path) -> None:
    from rerun_bindings import RrdReaderInternal

    from ftlog.cli.main import main

    fixture = Path(__file__).parents[2] / "fixtures" / "wrist_probe.mcap"
    assert main(["analyze", str(fixture), "--out", str(tmp_path), "-q"]) == 0
    reader = RrdReaderInternal(str(tmp_path / "session.rrd"))
    kinds = {e.kind: e for e in reader.store_entries()}
    assert set(kinds) == {"recording", "blueprint"}
    assert kinds["blueprint"].application_id == kinds["recording"].application_id == "ftlog"
    summary = reader.store(kinds["blueprint"]).summary()
    assert summary.count("ViewBlueprint:class_identifier") == 6
    assert "ViewportBlueprint:root_container" in summary


def test_the_recording_logged_while_localizing_is_write_rrds(
    tmp_path: Path, capture: list[tuple[Any, ...]], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``ftlog analyze`` logs the series and the robot on a thread while the contacts are
    localized, then the meshes and the events: the same calls, in the same order, as
    :func:`write_rrd` of the finished analysis (the UR5 with its meshes)."""
    from ftlog.export.session import analyze_to
    from ftlog.options import AnalyzeOptions

    monkeypatch.setenv("FTLOG_THREADS", "2")
    opts = AnalyzeOptions(package_paths=[ROOT / "tests" / "data"])
    a = analyze_to(ROOT / "fixtures" / "moving_6dof.mcap", tmp_path / "o", opts)
    overlapped = [c for c in capture if not str(c[1]).startswith(BLUEPRINT)]
    capture.clear()
    write_rrd(a, tmp_path / "after.rrd")
    after = [c for c in capture if not str(c[1]).startswith(BLUEPRINT)]
    assert len(overlapped) == len(after) > 10
    for x, y in zip(overlapped, after, strict=True):
        _equal(x, y)
    assert not list((tmp_path / "o").glob(".*.tmp"))


@pytest.mark.parametrize("change", ["clock offset", "identified"])
def test_outputs_given_before_a_check_changed_them_are_made_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, change: str
) -> None:
    """The robot's poses go to the recording while the contacts are detected, the frame
    table and the series once they are (while the checks run); a check that changes them
    (a clock offset: the frame table built again; a model identified on the session: the
    same frames, another prediction) starts the recording over and writes the table again:
    the recording written holds write_rrd's calls of the finished analysis, in order, and
    the table is the finished analysis' own."""
    import polars as pl

    import ftlog
    from ftlog.engine.view import frame_columns
    from ftlog.export.session import analyze_to

    calls: list[tuple[Any, tuple[Any, ...]]] = []
    for name in CAPTURED:
        real = getattr(rerun_bindings, name)

        def spy(*args: Any, _real: Any = real, _name: str = name, **kw: Any) -> Any:
            calls.append((kw.get("recording"), _normal(_name, args, kw)))
            return _real(*args, **kw)

        monkeypatch.setattr(rerun_bindings, name, spy)
    if change == "clock offset":
        session = tmp_path / "offset.mcap"
        ftlog.simulate("moving-6dof", session, seed=12, duration_s=8.0, clock_offset_s=0.03)
    else:
        session = ROOT / "fixtures" / "moving_6dof_err.mcap"
    monkeypatch.setenv("FTLOG_THREADS", "2")
    a = analyze_to(session, tmp_path / "o")
    if change == "clock offset":
        assert a.timeline.clock.corrected and a.timeline.clock.offset_s == pytest.approx(
            0.03, abs=2e-3
        )
    else:
        assert a.robot.identification is not None and not a.timeline.clock.corrected

    def logged(rec: Any) -> list[tuple[Any, ...]]:
        return [c for r, c in calls if r is rec and not str(c[1]).startswith(BLUEPRINT)]

    def recordings() -> list[Any]:  # (each with its blueprint's stream beside it)
        return [r for r in dict.fromkeys(r for r, _ in calls) if logged(r)]

    # those aborted (the robot posed before a coarse offset was found, the series before
    # the fine one, or before the model was identified), then the one written
    assert len(recordings()) >= 2
    overlapped = logged(recordings()[-1])
    calls.clear()
    write_rrd(a, tmp_path / "after.rrd")
    after = logged(recordings()[0])
    assert len(overlapped) == len(after) > 10
    for x, y in zip(overlapped, after, strict=True):
        _equal(x, y)
    assert not list((tmp_path / "o").glob(".*.tmp"))
    table = pl.read_parquet(tmp_path / "o" / "frames.parquet")
    want = frame_columns(
        a.timeline.frames, a.compensation.predicted, a.compensation.external, a.detection.in_contact
    )
    assert table.columns == list(want)
    for k, v in want.items():
        np.testing.assert_array_equal(table[k].to_numpy(), v, err_msg=k)
