"""The CLI end to end, through ``main()``: outputs, exit codes, one-line errors."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from ftlog.cli.main import main
from tests.conftest import ROOT

MOVING = ROOT / "fixtures" / "moving_6dof.mcap"
FREE = ROOT / "fixtures" / "free_6dof.mcap"


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def moving_out(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, str]:
    out = tmp_path_factory.mktemp("moving")
    before = _sha(MOVING)
    rc = main(["analyze", str(MOVING), "--out", str(out), "-q"])
    assert _sha(MOVING) == before  # inputs are never written
    return out, rc, before


def test_analyze_writes_every_output(moving_out: tuple[Path, int, str]) -> None:
    out, rc, _ = moving_out
    assert rc == 0
    for name in ("events.csv", "errors.csv", "frames.parquet", "report.md", "session.rrd"):
        assert (out / name).stat().st_size > 0, name
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temporary file


def test_moving_session_meets_the_accuracy_targets(moving_out: tuple[Path, int, str]) -> None:
    """Issue 2's acceptance figures on the bundled moving 6-DOF session (exact model)."""
    out, _, _ = moving_out
    err = pl.read_csv(out / "errors.csv")
    assert err["detected"].all()
    assert err["pos_err_m"].median() <= 0.005
    assert err["force_pct"].median() <= 2.0
    ev = pl.read_csv(out / "events.csv")
    assert len(ev) == len(err)  # no false event
    report = (out / "report.md").read_text()
    assert "## Errors against ground truth" in report


def test_frame_table_columns(moving_out: tuple[Path, int, str]) -> None:
    out, _, _ = moving_out
    df = pl.read_parquet(out / "frames.parquet")
    for c in (
        "t_ns",
        "fx_n",
        "mz_nm",
        "q_elbow_joint",
        "dq_elbow_joint",
        "ddq_elbow_joint",
        "pred_fz_n",
        "ext_mx_nm",
        "in_contact",
        "valid",
    ):
        assert c in df.columns, c
    assert df["t_ns"].dtype == pl.Int64
    assert df["in_contact"].sum() > 0


def test_free_session_residual_and_no_false_event(tmp_path: Path) -> None:
    rc = main(["analyze", str(FREE), "--out", str(tmp_path), "-q", "--no-rrd"])
    assert rc == 0
    assert len(pl.read_csv(tmp_path / "events.csv")) == 0
    text = (tmp_path / "report.md").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("- collision-free residual"))
    rms_f = float(line.split("RMS |F| ")[1].split(" N")[0])
    rms_m = float(line.split("RMS |M| ")[1].split(" N")[0])
    assert rms_f <= 0.5 and rms_m <= 0.05


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        (lambda d: d / "nope.mcap", "ftlog: error: {d}/nope.mcap: no such file"),
        (
            lambda d: _write(d / "x.mcap", b"hello"),
            "ftlog: error: {d}/x.mcap: is of an unknown kind, not a recording (ftlog reads MCAP "
            "files, ROS 1 bags and ROS 2 bag folders)",
        ),
        (
            lambda d: _write(d / "x.db3", b"SQLite format 3\x00" + b"\0" * 64),
            "ftlog: error: {d}/x.db3: is an SQLite database, a ROS 2 bag file? give the bag's "
            "folder (with its metadata.yaml)",
        ),
        (
            lambda d: _write(d / "empty.mcap", b""),
            "ftlog: error: {d}/empty.mcap: is an empty file, not a recording (ftlog reads MCAP "
            "files, ROS 1 bags and ROS 2 bag folders)",
        ),
        (
            lambda d: d,
            "ftlog: error: {d}: a folder with no recording (.mcap, .bag, ROS 2 bag folder)",
        ),
    ],
)
def test_bad_input_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], setup, message
) -> None:  # type: ignore[no-untyped-def]
    path = setup(tmp_path)
    rc = main(["analyze", str(path), "--out", str(tmp_path / "out"), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert err == [message.format(d=tmp_path)]


def _write(p: Path, data: bytes) -> Path:
    p.write_bytes(data)
    return p


def test_truncated_mcap_is_an_error_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(MOVING.read_bytes()[:300_000])
    rc = main(["analyze", str(cut), "--out", str(tmp_path / "o"), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc in (1, 3)
    assert len(err) >= 1 and all(e.startswith("ftlog: ") for e in err)
    assert "Traceback" not in "\n".join(err)


def test_urdf_without_sensor_frame(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    urdf = tmp_path / "r.urdf"
    urdf.write_text('<robot name="r"><link name="a"/></robot>')
    rc = main(["analyze", str(MOVING), "--urdf", str(urdf), "--out", str(tmp_path), "-q"])
    assert rc == 1
    assert capsys.readouterr().err.strip() == (
        "ftlog: error: the wrench's frame 'ft_sensor' is not a URDF link and no fixed "
        "/tf_static or /tf transform joins it to one (TF frames: none recorded; links: a…); "
        "name the sensor link with --sensor-frame"
    )


def test_urdf_without_the_recorded_joints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf = tmp_path / "r.urdf"
    urdf.write_text(
        '<robot name="r"><link name="ft_sensor"/><link name="b"/>'
        '<joint name="other" type="revolute"><parent link="ft_sensor"/>'
        '<child link="b"/><axis xyz="0 0 1"/></joint></robot>'
    )
    rc = main(["analyze", str(MOVING), "--urdf", str(urdf), "--out", str(tmp_path), "-q"])
    assert rc == 1
    assert capsys.readouterr().err.strip() == (
        "ftlog: error: the JointState topic /joint_states has no state for URDF joints other; "
        "give the matching URDF with --urdf, or hold them with --fixed-joint NAME=VALUE"
    )


def test_wrong_topic_names_what_exists(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["analyze", str(MOVING), "--wrench-topic", "/nope", "--out", str(tmp_path), "-q"])
    assert rc == 1
    assert capsys.readouterr().err.strip() == (
        "ftlog: error: --wrench-topic /nope: no such wrench topic (found: /ft_sensor/wrench)"
    )


def test_usage_error_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as ex:
        main(["analyze", str(MOVING), "--bias-window", "3:1"])
    assert ex.value.code == 2
    assert (
        "ftlog: error: argument --bias-window: expected 0 <= START < END, got '3:1'"
        in capsys.readouterr().err
    )


def test_identify_options_exclude_each_other(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as ex:
        main(["analyze", str(MOVING), "--identify", "--no-identify"])
    assert ex.value.code == 2
    assert (
        "ftlog: error: argument --no-identify: not allowed with argument --identify"
        in capsys.readouterr().err
    )
    with pytest.raises(SystemExit) as ex:
        main(["analyze", str(MOVING), "--shape-tolerance", "-0.01"])
    assert ex.value.code == 2
    assert (
        "ftlog: error: argument --shape-tolerance: must be positive: '-0.01'"
        in capsys.readouterr().err
    )


def test_every_command_help_has_an_example(capsys: pytest.CaptureFixture[str]) -> None:
    for cmd in ("analyze", "simulate"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        assert "example:\n  ftlog " + cmd in capsys.readouterr().out


def test_copied_input_never_written(tmp_path: Path) -> None:
    src = tmp_path / "s.mcap"
    shutil.copy(MOVING, src)
    src.chmod(0o444)  # read-only: analysis must still work
    assert main(["analyze", str(src), "--out", str(tmp_path / "o"), "-q", "--no-rrd"]) == 0


def test_rrd_quaternions_equal_scipy() -> None:
    from scipy.spatial.transform import Rotation

    from ftlog.export.rrd import quat_xyzw

    r = Rotation.random(2000, random_state=3)
    q = quat_xyzw(r.as_matrix())
    ref = r.as_quat()
    assert np.allclose(np.abs(np.sum(q * ref, axis=1)), 1.0, atol=1e-12)  # q and -q agree
    half_turns = np.array([np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1])])
    assert np.allclose(Rotation.from_quat(quat_xyzw(half_turns)).as_matrix(), half_turns)


BLAS = """
import os, sys
from ftlog.cli.main import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
import numpy  # (after main: as under the console script, numpy loads inside a command)
tasks = len(os.listdir("/proc/self/task")) if os.path.isdir("/proc/self/task") else 1
print(os.environ["OPENBLAS_NUM_THREADS"], os.environ["OMP_NUM_THREADS"], tasks)
"""


def test_cli_bounds_the_blas_threads_unless_the_user_set_them() -> None:
    """The block threads use the cores; a BLAS pool spinning beside them took their CPU.
    The CLI module loads no numpy, so the bound set in main() is the one BLAS reads (one
    thread: the process has no other)."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    probe = [sys.executable, "-c", "import ftlog.cli.main, sys; print('numpy' in sys.modules)"]
    assert subprocess.run(probe, capture_output=True, text=True, env=env).stdout == "False\n"
    cmd = [sys.executable, "-c", BLAS, "--version"]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env).stdout.split()[-3:]
    assert out == ["1", "1", "1"]
    mine = subprocess.run(
        cmd, capture_output=True, text=True, env={**env, "OPENBLAS_NUM_THREADS": "2"}
    ).stdout.split()[-3:]
    assert mine[:2] == ["2", "1"]
