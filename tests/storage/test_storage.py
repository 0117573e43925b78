"""Sessions and outputs in object storage (issue 38), against a real S3-compatible server on
127.0.0.1 (moto's standalone server, one for the module): no mock of the file system layer.

The sessions are written by mcap's and rosbags' own writers (tests/formats.py) or are the
repository's fixtures; every remote result is checked against the same file read from disk.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.conftest import ROOT

moto_server = pytest.importorskip("moto.server")
boto3 = pytest.importorskip("boto3")
pytest.importorskip("s3fs")

from ftlog.cli.main import main  # noqa: E402
from ftlog.fleet import run_batch  # noqa: E402
from ftlog.io import remote  # noqa: E402
from ftlog.io.session import read_raw, read_session  # noqa: E402
from ftlog.storage import url as storage_url  # noqa: E402
from tests import formats  # noqa: E402

BUCKET = "ftlog-fleet"
#: credentials the server accepts (moto takes any); they must appear in no output
KEY_ID = "AKIAFTLOGTESTKEY0001"
SECRET = "ftlogSecretValueThatMustNeverBePrinted0"
FIXTURES = ROOT / "fixtures"
EXP2 = sorted(FIXTURES.glob("paper_exp2_p0[1-6].mcap"))
OPTS: dict[str, Any] = {"rrd": False, "detection": {}}


class Server:
    """moto's server in this process (its buckets live on across a stop and a start)."""

    def __init__(self) -> None:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = int(s.getsockname()[1])
        self.endpoint = f"http://127.0.0.1:{self.port}"
        self.srv: Any = None

    def start(self) -> None:
        self.srv = moto_server.ThreadedMotoServer(ip_address="127.0.0.1", port=self.port)
        self.srv.start()
        for _ in range(100):  # bounded: 5 s
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.1).close()
                return
            except OSError:
                time.sleep(0.05)
        raise RuntimeError("moto server did not start")

    def stop(self) -> None:
        self.srv.stop()


@pytest.fixture(scope="module")
def s3(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Server, Any]]:
    import logging

    logging.getLogger("werkzeug").setLevel(logging.ERROR)
    env = {
        "AWS_ACCESS_KEY_ID": KEY_ID,
        "AWS_SECRET_ACCESS_KEY": SECRET,
        "AWS_DEFAULT_REGION": "us-east-1",
    }
    saved = {k: os.environ.get(k) for k in [*env, "AWS_ENDPOINT_URL"]}
    server = Server()
    server.start()
    os.environ.update(env, AWS_ENDPOINT_URL=server.endpoint)
    client = boto3.client("s3", endpoint_url=server.endpoint)
    client.create_bucket(Bucket=BUCKET)
    for p in EXP2:
        client.upload_file(str(p), BUCKET, f"fleet/{p.name}")
    try:
        yield server, client
    finally:
        server.stop()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _put(client: Any, local: Path, key: str) -> str:
    if local.is_dir():
        for f in sorted(local.rglob("*")):
            if f.is_file():
                client.upload_file(str(f), BUCKET, f"{key}/{f.relative_to(local).as_posix()}")
    else:
        client.upload_file(str(local), BUCKET, key)
    return f"s3://{BUCKET}/{key}"


def _keys(client: Any, prefix: str) -> list[str]:
    pages = client.get_paginator("list_objects_v2").paginate(Bucket=BUCKET, Prefix=prefix)
    return sorted(o["Key"] for page in pages for o in page.get("Contents", []))


def _same_recording(a: Any, b: Any) -> None:
    assert np.array_equal(a.wrench.t_ns, b.wrench.t_ns)
    assert np.array_equal(a.wrench.wrench, b.wrench.wrench)
    assert np.array_equal(a.joints.t_ns, b.joints.t_ns)
    assert np.array_equal(a.joints.position, b.joints.position, equal_nan=True)
    assert a.robot_description == b.robot_description
    assert a.metadata == b.metadata
    assert [(t.topic, t.count, t.first_ns, t.last_ns) for t in a.topics] == [
        (t.topic, t.count, t.first_ns, t.last_ns) for t in b.topics
    ]


@pytest.fixture(scope="module")
def with_blobs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """paper_exp2_p01 with 12 MiB of a topic ftlog does not use (random text: it does not
    compress away), recorded before the robot data (a calibration dump): its chunks hold
    nothing else."""
    import base64

    msgs = formats.load(FIXTURES / "paper_exp2_p01.mcap")
    t0 = min(m[2] for m in msgs)
    blob = formats.TS2.types["std_msgs/msg/String"]
    rng = np.random.default_rng(0)
    dump = []
    for k in range(12):
        text = base64.b64encode(rng.bytes(3 << 18)).decode()  # 1 MiB of text
        payload = bytes(formats.TS2.serialize_cdr(blob(text), "std_msgs/msg/String"))
        dump.append(("/calibration/dump", "std_msgs/msg/String", t0 - 10**9 + k, payload))
    dst = tmp_path_factory.mktemp("blobs") / "with_blobs.mcap"
    return formats.write_mcap(dump + msgs, dst, chunk_size=1 << 20)


def test_mcap_is_read_by_its_index_only_the_chunks_in_use(
    s3: tuple[Server, Any], with_blobs: Path
) -> None:
    _, client = s3
    url = _put(client, with_blobs, "blobs/with_blobs.mcap")
    remote.reads(clear=True)
    got = read_session(url)
    (read,) = remote.reads(clear=True)
    size = with_blobs.stat().st_size
    assert read[0] == url and read[2] == size
    assert read[1] < 0.1 * size  # the 12 MiB of the unused topic are not read
    _same_recording(got, read_session(with_blobs))
    assert got.path == url
    # every topic's count and times all the same: the skipped chunks' from their indexes
    assert {t.topic: t.count for t in got.topics}["/calibration/dump"] == 12


def test_http_and_file_urls(s3: tuple[Server, Any]) -> None:
    """The same reader through fsspec's HTTP file system (the server answers plain ranged
    GETs) and its local one (``file://``)."""
    server, client = s3
    pytest.importorskip("aiohttp")
    key = f"public/{EXP2[0].name}"  # readable without credentials, as a web server's
    client.upload_file(str(EXP2[0]), BUCKET, key, ExtraArgs={"ACL": "public-read"})
    want = read_session(EXP2[0])
    remote.reads(clear=True)
    _same_recording(read_session(f"{server.endpoint}/{BUCKET}/{key}"), want)
    _same_recording(read_session(EXP2[0].resolve().as_uri()), want)
    sizes = [r[2] for r in remote.reads(clear=True)]
    assert sizes == [EXP2[0].stat().st_size] * 2


@pytest.mark.parametrize(
    "layout", [{"summary": False}, {"chunked": False}, {"indexes": False, "summary": False}]
)
def test_mcap_without_summary_or_index_is_read_in_one_pass(
    s3: tuple[Server, Any], tmp_path: Path, layout: dict[str, bool]
) -> None:
    _, client = s3
    msgs = formats.load(FIXTURES / "paper_exp2_p02.mcap")
    local = formats.write_mcap(msgs, tmp_path / "s.mcap", **layout)
    url = _put(client, local, f"layouts/{'-'.join(layout)}.mcap")
    remote.reads(clear=True)
    _same_recording(read_session(url), read_session(local))
    (read,) = remote.reads(clear=True)
    assert read[1] <= read[2] + (64 << 10) + 16  # one pass, after the tail and head tried


def test_truncated_object_is_salvaged_as_a_truncated_file(
    s3: tuple[Server, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, client = s3
    msgs = formats.load(FIXTURES / "paper_exp2_p03.mcap")
    data = formats.write_mcap(msgs, tmp_path / "whole.mcap", chunk_size=32 << 10).read_bytes()
    local = tmp_path / "cut.mcap"
    local.write_bytes(data[: int(len(data) * 0.7)])
    url = _put(client, local, "cut/cut.mcap")
    assert main(["info", str(local), "--json"]) == 3
    want = json.loads(capsys.readouterr().out)
    assert main(["info", url, "--json"]) == 3
    out = capsys.readouterr()
    got = json.loads(out.out)
    assert got["topics"] == want["topics"]
    assert "cut at byte" in out.err and "partial" in out.err
    rec, rec_local = read_session(url), read_session(local)
    _same_recording(rec, rec_local)
    assert rec.warnings and rec.warnings[0].startswith("partial")


def test_ros1_bag_and_ros2_bag_folder(s3: tuple[Server, Any], tmp_path: Path) -> None:
    _, client = s3
    msgs = formats.load(FIXTURES / "paper_exp2_p04.mcap")
    bag1 = formats.write_rosbag1(msgs, tmp_path / "s.bag", "lz4")
    bag2 = formats.write_rosbag2(msgs, tmp_path / "s2", "sqlite3", files=2)
    url1 = _put(client, bag1, "bags/s.bag")
    url2 = _put(client, bag2, "bags/s2")
    remote.reads(clear=True)
    r1 = read_session(url1)
    _same_recording(r1, read_session(bag1))
    assert r1.format == "ros1-bag"
    (read,) = remote.reads(clear=True)
    assert read[1] < 1.2 * read[2]  # the index, then the chunks (a block of each header)
    r2 = read_session(url2)
    _same_recording(r2, read_session(bag2))
    assert r2.path == url2 and r2.format == "ros2-bag"


def test_cli_analyze_to_the_bucket_same_outputs_no_secret(
    s3: tuple[Server, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    server, client = s3
    url = f"s3://{BUCKET}/fleet/paper_exp2_p05.mcap"
    args = ["--no-rrd", "-q", f"--storage-option=key={KEY_ID}", f"--storage-option=secret={SECRET}"]
    args += [f"--storage-option=endpoint_url={server.endpoint}"]
    assert main(["analyze", str(EXP2[4]), "--out", str(tmp_path / "local"), "--no-rrd", "-q"]) == 0
    capsys.readouterr()
    assert main(["analyze", url, "--out", f"s3://{BUCKET}/reports/p05", *args]) == 0
    printed = capsys.readouterr()
    assert "read 0.37 of 0.37 MiB (100.0 %)" in printed.err  # bytes read, object size
    keys = _keys(client, "reports/p05/")
    local = sorted(p.name for p in (tmp_path / "local").iterdir())
    assert [k.rsplit("/", 1)[1] for k in keys] == local  # no temporary key left
    body = client.get_object(Bucket=BUCKET, Key="reports/p05/events.csv")["Body"].read()
    assert body == (tmp_path / "local" / "events.csv").read_bytes()
    # info and convert take URLs too; convert writes to the bucket
    assert main(["info", url, *args[2:]]) == 0
    assert main(["convert", url, "--out", f"s3://{BUCKET}/conv/p05.parquet", *args[1:]]) == 0
    assert main(["convert", str(EXP2[4]), "--out", str(tmp_path / "p05.parquet"), "-q"]) == 0
    got = client.get_object(Bucket=BUCKET, Key="conv/p05.parquet")["Body"].read()
    assert got == (tmp_path / "p05.parquet").read_bytes()
    printed2 = capsys.readouterr()
    texts = [printed.out, printed.err, printed2.out, printed2.err]
    texts += [
        client.get_object(Bucket=BUCKET, Key=k)["Body"].read().decode("latin-1") for k in keys
    ]
    for text in texts:
        assert SECRET not in text and KEY_ID not in text


@pytest.mark.long
def test_identify_and_check_take_urls(
    s3: tuple[Server, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, client = s3
    url = f"s3://{BUCKET}/fleet/paper_exp2_p01.mcap"
    urdf = _put(client, FIXTURES / "paper_3dof.urdf", "models/paper_3dof.urdf")  # a model too
    model = ["--urdf", str(FIXTURES / "paper_3dof.urdf")]
    local = main(["identify", str(EXP2[0]), "--out", str(tmp_path / "id.urdf"), *model, "-q"])
    out = f"s3://{BUCKET}/ident/id.urdf"
    assert main(["identify", url, "--out", out, "--urdf", urdf, "-q"]) == local
    assert _keys(client, "ident/") == ["ident/id.md", "ident/id.params.csv", "ident/id.urdf"]
    for name in ("id.urdf", "id.params.csv"):
        got = client.get_object(Bucket=BUCKET, Key=f"ident/{name}")["Body"].read()
        assert got == (tmp_path / name).read_bytes()
    # check: a fixtures prefix (its expected results made here for one session)
    fx = tmp_path / "fx"
    (fx / "expected").mkdir(parents=True)
    shutil.copy(EXP2[0], fx)
    from ftlog.check import results_omega

    full = json.loads((FIXTURES / "expected" / "paper_exp2.json").read_text())
    one = {EXP2[0].name: full["results"][EXP2[0].name]}
    spec = {**full, "sessions": list(one), "results": one, "omega": results_omega(one)}
    (fx / "expected" / "one.json").write_text(json.dumps(spec))
    prefix = _put(client, fx, "fixtures")
    capsys.readouterr()
    assert main(["check", prefix, "-q"]) == 0
    assert "ok: one.json" in capsys.readouterr().err
    assert main(["check", prefix, "--update", "-q"]) == 1  # the store is not rewritten


def test_errors_name_no_secret_and_write_nothing(
    s3: tuple[Server, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    _, client = s3
    shown = storage_url.redact(f"https://user:{SECRET}@host/x.mcap?sig={SECRET[::-1]} {SECRET}")
    assert shown == "https://***@host/x.mcap?*** ***"  # the environment's secret too
    url = f"s3://{BUCKET}/fleet/nothing.mcap"
    out = f"s3://{BUCKET}/reports/failed"
    assert main(["analyze", url, "--out", out, f"--storage-option=secret={SECRET}", "-q"]) == 1
    err = capsys.readouterr().err  # a secret without its key: botocore's error, not retried
    assert err.startswith(f"ftlog: error: {url}") and "PartialCredentialsError" in err
    creds = [f"--storage-option=key={KEY_ID}", f"--storage-option=secret={SECRET}"]
    assert main(["analyze", url, "--out", out, *creds, "-q"]) == 1
    err += capsys.readouterr().err
    assert err.strip().splitlines()[-1] == f"ftlog: error: {url}: no such object"
    assert SECRET not in err
    assert _keys(client, "reports/failed") == []  # a failed analysis publishes nothing
    # a reader that is not a recording: one line, nothing written
    client.put_object(Bucket=BUCKET, Key="junk/notes.mcap", Body=b"not a recording")
    assert main(["analyze", f"s3://{BUCKET}/junk/notes.mcap", "--out", out, "-q"]) == 1
    assert "not a recording" in capsys.readouterr().err
    assert _keys(client, "reports/failed") == []


@pytest.fixture(scope="module")
def long_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A simulated session (moving_6dof, 20 s at 1 kHz) rewritten by mcap's writer in
    chunks of 128 KiB: many ranges to read, the last ones inside the tail read first."""
    msgs = formats.load(FIXTURES / "moving_6dof.mcap")
    return formats.write_mcap(
        msgs, tmp_path_factory.mktemp("long") / "s.mcap", chunk_size=128 << 10
    )


@pytest.fixture(scope="module")
def in_blocks_local(long_session: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``ftlog analyze --block-seconds 3`` of the session on disk: the outputs' folder."""
    out = tmp_path_factory.mktemp("blocks-local")
    assert main(["analyze", str(long_session), "--out", str(out), "--no-rrd", "-q",
                 "--block-seconds", "3"]) == 0  # fmt: skip
    return out


def test_url_session_in_blocks_as_from_disk(
    s3: tuple[Server, Any],
    long_session: Path,
    in_blocks_local: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A session in the bucket goes to the block engine on its object's size (here: over a
    small --memory-limit) and with --block-seconds, read by ranges never longer than a read
    may be (the object is never held whole): the same events.csv and frame table as the
    same session analyzed in blocks from disk, the same events as analyzed whole."""
    from ftlog.storage import remote as storage_remote

    _, client = s3
    url = _put(client, long_session, "long/s.mcap")
    size = long_session.stat().st_size
    from ftlog.heap import session_bytes

    assert session_bytes([url]) == storage_remote.size_of(f"s3://{BUCKET}/long") == size
    monkeypatch.setattr(storage_remote, "MAX_READ", 256 << 10)
    longest = [0]
    real = storage_remote.RemoteObject.read

    def read(self: Any, start: int, end: int) -> bytes:
        data = real(self, start, end)
        longest[0] = max(longest[0], len(data))
        return data

    monkeypatch.setattr(storage_remote.RemoteObject, "read", read)
    capsys.readouterr()
    outs = {}
    for how, extra in (("limit", ["--memory-limit", "64M"]), ("seconds", ["--block-seconds", "3"])):
        outs[how] = f"s3://{BUCKET}/long-out/{how}"
        assert main(["analyze", url, "--out", outs[how], "--no-rrd", "-q", *extra]) == 0
        err = capsys.readouterr().err
        assert "analyzed in blocks of" in err
        assert f"ftlog: note: {url}: read" in err  # the bytes read, against the size
    assert 0 < longest[0] <= 256 << 10 < size  # ranged reads only
    got = client.get_object(Bucket=BUCKET, Key="long-out/seconds/events.csv")["Body"].read()
    assert got == (in_blocks_local / "events.csv").read_bytes()
    table = client.get_object(Bucket=BUCKET, Key="long-out/seconds/frames.parquet")["Body"].read()
    (tmp_path / "frames.parquet").write_bytes(table)
    import polars as pl

    want = pl.read_parquet(in_blocks_local / "frames.parquet")
    assert pl.read_parquet(tmp_path / "frames.parquet").equals(want)
    # whole: the same events (the blocks' floats differ from the whole's in the last bits)
    monkeypatch.setattr(storage_remote.RemoteObject, "read", real)
    assert main(["analyze", url, "--out", str(tmp_path / "whole"), "--no-rrd", "-q"]) == 0
    assert "analyzed in blocks" not in capsys.readouterr().err
    whole = pl.read_csv(tmp_path / "whole" / "events.csv")
    blocks = pl.read_csv(in_blocks_local / "events.csv")
    assert len(whole) > 0
    assert whole["t_start_ns"].to_list() == blocks["t_start_ns"].to_list()
    assert whole["link"].to_list() == blocks["link"].to_list()


@pytest.mark.parametrize("layout", ["no-summary", "ros1-bag", "ros2-bag"])
def test_other_layouts_at_a_url_in_blocks_as_from_disk(
    s3: tuple[Server, Any], tmp_path: Path, layout: str
) -> None:
    """An MCAP without summary (one streaming pass), a ROS 1 bag (its index, then the
    chunks) and a ROS 2 bag folder (copied first) in the bucket, analyzed in blocks: the
    events.csv of the same recording analyzed in blocks from disk."""
    from ftlog.engine.run import EngineSettings
    from ftlog.export.session import analyze_to

    _, client = s3
    msgs = formats.load(FIXTURES / "moving_6dof.mcap")
    if layout == "no-summary":
        local = formats.write_mcap(msgs, tmp_path / "s.mcap", summary=False)
    elif layout == "ros1-bag":
        local = formats.write_rosbag1(msgs, tmp_path / "s.bag", "lz4")
    else:
        local = formats.write_rosbag2(msgs, tmp_path / "s2", "sqlite3")
    url = _put(client, local, f"layouts-blocks/{local.name}")
    engine = EngineSettings(block_s=3.3)
    remote.reads(clear=True)
    a = analyze_to(url, tmp_path / "url", rrd=False, engine=engine)
    got = [r[0] for r in remote.reads(clear=True)]
    assert got == ([] if layout == "ros2-bag" else [url])  # (a bag folder: copied, not read)
    b = analyze_to(local, tmp_path / "local", rrd=False, engine=engine)
    assert a.timeline.block_s == b.timeline.block_s == 3.3
    assert a.recording.path == url and a.recording.format == b.recording.format
    events = (tmp_path / "url" / "events.csv").read_bytes()
    assert events == (tmp_path / "local" / "events.csv").read_bytes()
    assert len(a.localization.events) > 0


def test_a_robot_model_at_a_url_through_the_api_and_the_cli(
    s3: tuple[Server, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``urdf="s3://…"`` (a URDF, or a xacro: expanded from its local copy) gives the events
    of the same model from disk; an object larger than a robot description may be is
    refused before it is read, in one line."""
    import ftlog
    from ftlog.dynamics.urdf import MAX_URDF_BYTES
    from ftlog.errors import FtlogError

    _, client = s3
    model = FIXTURES / "paper_3dof.urdf"
    xacro = tmp_path / "paper_3dof.urdf.xacro"
    text = model.read_text().replace(
        "<robot ", '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" '
    )
    xacro.write_text(text)
    session = f"s3://{BUCKET}/fleet/paper_exp2_p01.mcap"
    want = ftlog.analyze(EXP2[0], urdf=model).events
    assert len(want) > 0
    for local in (model, xacro):
        url = _put(client, local, f"models/{local.name}")
        assert ftlog.analyze(session, urdf=url).events.equals(want)
    big = tmp_path / "big.urdf"
    big.write_bytes(b" " * (MAX_URDF_BYTES + 1))
    url = _put(client, big, "models/big.urdf")
    remote.reads(clear=True)
    with pytest.raises(FtlogError, match="bytes it may have"):
        ftlog.analyze(session, urdf=url)
    assert remote.reads() == []  # nothing of the session read either
    assert main(["analyze", session, "--urdf", url, "--out", str(tmp_path / "o"), "-q"]) == 1
    assert capsys.readouterr().err.startswith(f"ftlog: error: {url}: {MAX_URDF_BYTES + 1} bytes")
    assert not (tmp_path / "o").exists()


def test_connection_cut_mid_read_is_retried(s3: tuple[Server, Any]) -> None:
    """The server stopped after the summary is read and started again 1 s later: the chunk
    reads fail, are retried with backoff, and the session is read whole."""
    server, _ = s3
    url = f"s3://{BUCKET}/fleet/paper_exp2_p06.mcap"
    cut: list[threading.Timer] = []

    def progress(msg: str) -> None:
        if not cut:  # the first report comes after the summary, before any chunk
            server.stop()
            cut.append(threading.Timer(1.0, server.start))
            cut[0].start()

    t0 = time.perf_counter()
    raw = read_raw(url, progress)
    cut[0].join()
    assert cut and time.perf_counter() - t0 >= 1.0
    local = read_raw(EXP2[5])
    assert {k: t.count for k, t in raw.topics.items()} == {
        k: t.count for k, t in local.topics.items()
    }
    assert not raw.problems and raw.partial is None


def test_batch_resumes_against_the_bucket(s3: tuple[Server, Any]) -> None:
    _, client = s3
    client.upload_file(str(EXP2[0]), BUCKET, f"small/{EXP2[0].name}")
    out = f"s3://{BUCKET}/small-out"
    first = run_batch([f"s3://{BUCKET}/small/"], out, OPTS, jobs=1)
    assert first.ran == ["paper_exp2_p01"] and not first.failed
    assert "small-out/paper_exp2_p01/report.md" in _keys(client, "small-out/")
    client.upload_file(str(EXP2[1]), BUCKET, f"small/{EXP2[1].name}")
    again = run_batch([f"s3://{BUCKET}/small/"], out, OPTS, jobs=1)
    assert again.skipped == ["paper_exp2_p01"]  # its outputs are complete in the bucket
    assert again.ran == ["paper_exp2_p02"]
    keys = _keys(client, "small-out/")
    assert "small-out/manifest.jsonl" in keys and "small-out/fleet.md" in keys
    assert not [k for k in keys if "/.manifest/" in k or k.endswith(".tmp")]


def _dask(*args: str, cwd: Path) -> subprocess.Popen[bytes]:
    exe = Path(sys.executable).with_name("dask")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "distributed.cli.dask_spec"]
    return subprocess.Popen(
        [*cmd, *args],
        cwd=cwd,
        # one thread a worker, as the local pool's workers run
        env={**os.environ, "FTLOG_THREADS": "1", "POLARS_MAX_THREADS": "1"},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )


@pytest.mark.long
def test_fleet_on_a_dask_cluster_with_only_the_bucket_shared(
    s3: tuple[Server, Any], tmp_path: Path
) -> None:
    """A dask-scheduler and two dask-workers, each in a folder of its own (no shared disk):
    the fleet of 6 in the bucket gives the report of a local pool on local copies."""
    pytest.importorskip("distributed")
    _, client = s3
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    address = f"tcp://127.0.0.1:{port}"
    procs = []
    dirs = [tmp_path / n for n in ("scheduler", "w1", "w2")]
    for d in dirs:
        d.mkdir()
    try:
        procs.append(
            _dask(
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--no-dashboard",
                cwd=dirs[0],
            )
        )
        for d in dirs[1:]:
            procs.append(
                _dask(
                    "worker",
                    address,
                    "--nworkers",
                    "1",
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                    "--local-directory",
                    str(d),
                    cwd=d,
                )
            )
        from distributed import Client

        with Client(address, timeout=60) as dc:
            dc.wait_for_workers(2, timeout=60)
            res = run_batch([f"s3://{BUCKET}/fleet/"], f"s3://{BUCKET}/dask-out", OPTS, client=dc)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
    copies = tmp_path / "copies"
    copies.mkdir()
    for p in EXP2:
        shutil.copy(p, copies)
    local = run_batch([copies], tmp_path / "local", OPTS, jobs=2)
    assert len(res.ran) == 6 and not res.failed

    def strip(rows: list[dict[str, Any]]) -> str:  # (JSON: NaN medians compare equal)
        drop = ("seconds", "out", "session", "sha256")
        return json.dumps([{k: v for k, v in r.items() if k not in drop} for r in rows])

    assert strip(res.summaries) == strip(local.summaries)
    fleet = client.get_object(Bucket=BUCKET, Key="dask-out/fleet.md")["Body"].read().decode()
    want = (tmp_path / "local" / "fleet.md").read_text()
    assert fleet.replace(f"s3://{BUCKET}/fleet", str(copies)) == want.replace(
        str(tmp_path / "local"), f"s3://{BUCKET}/dask-out"
    )
    assert len([k for k in _keys(client, "dask-out/") if k.endswith("/report.md")]) == 6


def test_packages_at_a_url_give_the_meshes_and_the_xacro_includes(
    s3: tuple[Server, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--package-path s3://…``: the example-robot-data wheel's share/ in the bucket gives
    every mesh of the fixture's UR5 (report.md names the URL) and the same events as from
    disk; franka_description's catkin tree there expands its xacro as from disk; a prefix
    holding more than a package path may is refused in one line, naming no secret."""
    from ftlog.dynamics import resources
    from ftlog.dynamics.xacro_run import expand
    from tests.conftest import DATA

    _, client = s3
    share = _put(client, FIXTURES / "share", "pkgs/share")
    session = FIXTURES / "moving_6dof.mcap"
    local = tmp_path / "local"
    args = ["--no-rrd", "-q"]
    assert main(["analyze", str(session), "--out", str(local), *args, "--package-path",
                 str(FIXTURES / "share")]) == 0  # fmt: skip
    out = tmp_path / "url"
    assert main(["analyze", str(session), "--out", str(out), *args, "--package-path", share]) == 0
    report = (out / "report.md").read_text(encoding="utf-8")
    assert f"package://example-robot-data: 14 of 14 found in `{share}/example-robot-data`" in report
    assert "every mesh the description names was found" in report
    assert (out / "events.csv").read_bytes() == (local / "events.csv").read_bytes()
    # a catkin tree's xacro, its $(find franka_description) includes from the bucket
    src = _put(client, DATA / "franka" / "src", "pkgs/catkin/src")
    xacro = Path("franka_ros/franka_description/robots/panda/panda.urdf.xacro")
    want = expand(DATA / "franka" / "src" / xacro, {"hand": "true"}, [DATA / "franka" / "src"])
    (tree,) = resources.package_paths([src])[:1]
    got = expand(tree / xacro, {"hand": "true"}, [tree])
    mine = re.compile(r"autogenerated by xacro from \S+")  # (the file's own path)
    assert mine.sub("", got) == mine.sub("", want) and "panda_hand" in got
    # the xacro itself in the bucket, in that package path: taken from its copy (the
    # includes beside it), as the API's and the CLI's --urdf take it
    from ftlog.options import from_settings

    opts = from_settings({"urdf": f"{src}/{xacro.as_posix()}", "package_paths": [src]})
    assert opts.urdf == tree / xacro and opts.package_paths == [src]
    # bounded: a prefix with more files than a package path may hold is not copied
    many = _put(client, FIXTURES / "share", "pkgs/many")
    old = resources.PACKAGE_MAX_FILES
    try:
        resources.PACKAGE_MAX_FILES = 3
        capsys.readouterr()
        rc = main(["analyze", str(session), "--out", str(tmp_path / "x"), *args,
                   "--package-path", many])  # fmt: skip
    finally:
        resources.PACKAGE_MAX_FILES = old
    err = capsys.readouterr().err
    assert rc == 1 and err.count("\n") == 1, err
    assert err.startswith(f"ftlog: error: {many}: ") and "over the 3 files" in err
    assert SECRET not in err and KEY_ID not in err
    assert not any((tmp_path / "x").glob("*"))  # no output written
    # a prefix with no package under it, and a --urdf under a package path that is not there
    from ftlog.errors import ModelError
    from ftlog.storage.url import StorageError

    with pytest.raises(StorageError, match=re.escape("no .xml, .urdf, .xacro")):
        resources.package_paths([f"s3://{BUCKET}/pkgs/nothing-here"])
    with pytest.raises(ModelError, match="not among the descriptions copied"):
        resources.description_file(f"{src}/robot.txt", [src])


class Throttling:
    """A forwarding proxy in front of the server that answers the first ``budget`` ranged
    GETs with S3's throttling answer (503 SlowDown), as a store under load does."""

    def __init__(self, upstream_port: int, budget: float) -> None:
        import http.client
        from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

        self.budget, self.throttled, self.forwarded = budget, 0, 0
        lock = threading.Lock()
        me = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *_a: Any) -> None:
                pass

            def _any(self) -> None:
                n = int(self.headers.get("Content-Length") or 0)
                body = self.rfile.read(n) if n else None
                with lock:
                    throttle = self.command == "GET" and "Range" in self.headers
                    throttle = throttle and me.throttled < me.budget
                    me.throttled += throttle
                    me.forwarded += not throttle
                if throttle:
                    text = (
                        b"<?xml version='1.0' encoding='UTF-8'?><Error><Code>SlowDown</Code>"
                        b"<Message>Please reduce your request rate.</Message></Error>"
                    )
                    self.send_response(503)
                    self.send_header("Content-Type", "application/xml")
                    self.send_header("Content-Length", str(len(text)))
                    self.end_headers()
                    self.wfile.write(text)
                    return
                conn = http.client.HTTPConnection("127.0.0.1", upstream_port, timeout=30)
                conn.request(self.command, self.path, body, dict(self.headers))
                resp = conn.getresponse()
                data = resp.read()
                self.send_response(resp.status)
                head = self.command == "HEAD"  # (its length is the object's)
                skip = {"transfer-encoding", "connection"} | (set() if head else {"content-length"})
                for k, v in resp.getheaders():
                    if k.lower() not in skip:
                        self.send_header(k, v)
                if not head:
                    self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)
                conn.close()

            do_GET = do_PUT = do_POST = do_HEAD = do_DELETE = _any

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.endpoint = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.mark.long
def test_throttling_is_retried_then_fails_in_one_line(
    s3: tuple[Server, Any], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Throttled reads (503 SlowDown from a proxy in front of the server) are retried with
    backoff to the same recording as from disk; a store that never stops throttling fails
    the session after the bounded attempts with one line naming no secret."""
    from ftlog.storage import remote as storage_remote

    server, _ = s3
    url = f"s3://{BUCKET}/fleet/paper_exp2_p03.mcap"
    monkeypatch.setattr(storage_remote, "BACKOFF_S", 0.01)
    proxy = Throttling(server.port, budget=3)
    try:
        storage_url.set_options({"endpoint_url": proxy.endpoint})
        raw = read_raw(url)
        assert proxy.throttled == 3 and proxy.forwarded > 0
        local = read_raw(EXP2[2])
        assert {k: t.count for k, t in raw.topics.items()} == {
            k: t.count for k, t in local.topics.items()
        }
        assert not raw.problems and raw.partial is None
        proxy.budget = float("inf")  # a store that never stops throttling
        import s3fs

        # (s3fs's own retries nest: 5 of its tries in each of 5 per request; ftlog's bound
        # is what is tested here)
        monkeypatch.setattr(s3fs.S3FileSystem, "retries", 1)
        t0 = time.perf_counter()
        rc = main(["analyze", url, "--out", f"s3://{BUCKET}/throttled", "--no-rrd", "-q",
                   f"--storage-option=endpoint_url={proxy.endpoint}"])  # fmt: skip
        assert time.perf_counter() - t0 < 10.0
    finally:
        storage_url.set_options({})
        proxy.close()
    err = capsys.readouterr().err
    assert rc == 1 and err.count("\n") == 1, err
    assert err.startswith(f"ftlog: error: {url}") and "failed after 5 attempts" in err
    assert "reduce your request rate" in err
    assert SECRET not in err and KEY_ID not in err


def test_a_session_split_into_files_under_a_prefix(s3: tuple[Server, Any], tmp_path: Path) -> None:
    """A prefix holding the three files a recorder split one session into (written by
    mcap's own writer) is that one session, whole and in blocks: the events of the same
    folder on disk, byte for byte."""
    from tests.formats import load, write_mcap

    _, client = s3
    msgs = load(FIXTURES / "paper_exp2_p04.mcap")
    t0, t1 = msgs[0][2], msgs[-1][2]
    folder = tmp_path / "split"
    folder.mkdir()
    for k in range(3):
        lo, hi = t0 + k * (t1 - t0) // 3, t0 + (k + 1) * (t1 - t0) // 3 + (k == 2)
        write_mcap([m for m in msgs if lo <= m[2] < hi], folder / f"part_{k}.mcap")
    prefix = _put(client, folder, "split") + "/"
    for extra in ([], ["--block-seconds", "2"]):
        name = "blocks" if extra else "whole"
        args = ["--no-rrd", "-q", *extra]
        assert main(["analyze", str(folder), "--out", str(tmp_path / f"l_{name}"), *args]) == 0
        assert main(["analyze", prefix, "--out", str(tmp_path / f"u_{name}"), *args]) == 0
        got = (tmp_path / f"u_{name}" / "events.csv").read_bytes()
        assert got == (tmp_path / f"l_{name}" / "events.csv").read_bytes()
        assert got.count(b"\n") > 1  # the session's contact is there
