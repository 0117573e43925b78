"""What the viewer shows of the contacts at a moment, read back from session.rrd.

The oracle is rerun's own query engine: the recording is read by rerun's reader and queried
with its dataframe API at chosen times, with latest-at filling (what the viewer's 3D view
draws at its time cursor). At any moment only the contacts of that moment are there; each
is gone from its event's end on, and its point stays as a small mark on its link. The
bundled session with the UR5's collision meshes (``--package-path tests/data``): the meshes
found are drawn. ``tests/viewer_shots.py`` checks the same on screenshots of rerun's web
viewer.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ftlog.contact.surface import Mesh
from ftlog.engine.result import Analysis
from ftlog.engine.stages import analyze
from ftlog.export.rrd import ARROW_M_PER_N, MAX_VIEW_FACES, write_rrd
from ftlog.options import AnalyzeOptions
from tests.conftest import ROOT

pytest.importorskip("rerun")
pytest.importorskip("datafusion")  # rerun's dataframe API runs on it (rerun-sdk's catalog extra)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Analysis, Any]:
    from rerun.chunk import RrdReader

    a = analyze(
        ROOT / "fixtures" / "moving_6dof.mcap",
        AnalyzeOptions(package_paths=[ROOT / "tests" / "data"]),
    )
    path = tmp_path_factory.mktemp("view") / "session.rrd"
    write_rrd(a, path)
    return a, RrdReader(path).stream().collect()


def _at(store: Any, contents: list[str], times: list[int]) -> list[dict[str, Any]]:
    """One row per time in ``times``: every component of ``contents`` latest at that time
    (None where nothing was ever logged)."""
    import pyarrow as pa

    idx = np.array(sorted(set(times)), "datetime64[ns]")
    table = store.reader(
        index="time", contents=contents, fill_latest_at=True, using_index_values=idx
    ).to_arrow_table()
    cols = {n: table[n] for n in table.column_names if n not in ("time", "log_time")}
    t = table["time"].cast(pa.int64()).to_pylist()
    return [{"t": ti, **{n: c[i].as_py() for n, c in cols.items()}} for i, ti in enumerate(t)]


def test_the_contacts_of_a_moment_and_only_those(recorded: tuple[Analysis, Any]) -> None:
    a, store = recorded
    events = a.localization.events
    assert len(events) >= 5 and all(e.t_start_ns < e.t_end_ns for e in events)
    times = [events[0].t_start_ns - 1, int(a.timeline.frames.t_ns[-1])]
    for e in events:
        times += [e.t_start_ns, e.t_peak_ns, e.t_end_ns - 1, e.t_end_ns]
    rows = _at(store, ["/contact/**"], times)
    assert len(rows) == len(set(times))
    for row in rows:
        t = row["t"]
        for e in events:
            now = e.t_start_ns <= t < e.t_end_ns
            ent = f"/contact/{e.event_id}"
            strips = row.get(f"{ent}/lines:LineStrips3D:strips")
            assert bool(strips) == now, (e.event_id, t)
            if not e.loc.localized:
                continue
            vectors = row[f"{ent}/force:Arrows3D:vectors"]
            labels = row[f"{ent}/force:Arrows3D:labels"]
            if not now:  # cleared: nothing at all of it (or not yet logged)
                assert not vectors and not labels, (e.event_id, t)
                continue
            assert len(strips) == 12
            np.testing.assert_allclose(vectors[0], e.force * ARROW_M_PER_N, rtol=1e-6)
            assert labels[0].startswith(f"event {e.event_id}: {e.peak_force_n:.0f} N on ")
            assert e.loc.link is not None and e.loc.link in labels[0]
        # never two events' lines at once
        shown = [k for k, v in row.items() if k.endswith(":LineStrips3D:strips") and v]
        assert len(shown) <= 1


def test_the_contacts_that_have_ended_stay_as_marks_on_their_links(
    recorded: tuple[Analysis, Any],
) -> None:
    a, store = recorded
    events = [e for e in a.localization.events if e.loc.localized]
    links = sorted({str(e.loc.link) for e in events})
    assert set(links) <= set(a.robot.model.link_body())
    times = [e.t_end_ns - 1 for e in events] + [e.t_end_ns for e in events]
    times.append(int(a.timeline.frames.t_ns[-1]))
    rows = _at(store, [f"/robot/{ln}/contacts" for ln in links], times)
    for row in rows:
        for ln in links:
            ended = [e for e in events if e.loc.link == ln and e.t_end_ns <= row["t"]]
            pts = row.get(f"/robot/{ln}/contacts:Points3D:positions") or []
            want = np.array([e.loc.p_link for e in ended]).reshape(-1, 3)
            np.testing.assert_allclose(np.array(pts).reshape(-1, 3), want, atol=1e-6)
    last = rows[-1]  # the session's end: every localized contact has its mark
    assert sum(len(last.get(f"/robot/{ln}/contacts:Points3D:positions") or []) for ln in links) == (
        len(events)
    )


def test_the_meshes_found_are_drawn(recorded: tuple[Analysis, Any]) -> None:
    a, store = recorded
    assert a.robot.surfaces is not None
    table = store.reader(index=None, contents=["/robot/**"]).to_arrow_table()
    drawn = {
        n.split(":")[0]: len(table[n][0].as_py())
        for n in table.column_names
        if n.endswith(":Mesh3D:vertex_positions")
    }
    want = {}
    for ln in a.robot.model.link_body():
        meshes = [m for m in a.robot.surfaces.shapes(ln) if isinstance(m, Mesh)]
        for k, m in enumerate(meshes):
            if len(m.tri) <= MAX_VIEW_FACES:
                want[f"/robot/{ln}/mesh_{k}"] = 3 * len(m.tri)
    assert len(want) >= 6  # the UR5's collision meshes, found in tests/data
    assert drawn == want


@pytest.mark.skipif(
    not os.environ.get("FTLOG_VIEWER_SHOTS") or shutil.which("chromium") is None,
    reason="minutes of WebGL on the software rasterizer: set FTLOG_VIEWER_SHOTS=1 (and "
    "install Debian's chromium) to run tests/viewer_shots.py here",
)
def test_the_web_viewer_shows_it(tmp_path: Path) -> None:
    from tests.viewer_shots import main

    assert main(["--out", str(tmp_path)]) == 0
    assert len(list(tmp_path.glob("*.png"))) == 4
