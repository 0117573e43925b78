"""Sessions and outputs in Google Cloud Storage (issue 38), against a real GCS server on
127.0.0.1 (gcp-storage-emulator, from PyPI, in this process): no mock of the file system
layer. The S3 matrix is tests/storage/test_storage.py; this is the same path through
gcsfs: a session read by its ranges whole and in blocks, outputs uploaded whole."""

from __future__ import annotations

import logging
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import ROOT

emulator = pytest.importorskip("gcp_storage_emulator.server")
gcsfs = pytest.importorskip("gcsfs")

from ftlog.cli.main import main  # noqa: E402

BUCKET = "ftlog-gcs"
SESSION = ROOT / "fixtures" / "paper_exp2_p02.mcap"


@pytest.fixture(scope="module")
def gcs() -> Iterator[tuple[Any, list[str]]]:
    """The server, a client of it, and the CLI's storage options that reach it."""
    logging.getLogger("gcp_storage_emulator").setLevel(logging.CRITICAL)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    server = emulator.create_server("127.0.0.1", port, in_memory=True, default_bucket=BUCKET)
    server.start()
    endpoint = f"http://127.0.0.1:{port}"
    fs = gcsfs.GCSFileSystem(token="anon", endpoint_url=endpoint, project="test")
    fs.put_file(str(SESSION), f"{BUCKET}/fleet/{SESSION.name}")
    try:
        yield fs, ["--storage-option=token=anon", f"--storage-option=endpoint_url={endpoint}"]
    finally:
        server.stop()
        from ftlog.storage.url import set_options

        set_options({})


def test_gcs_session_whole_and_in_blocks_with_outputs_in_the_bucket(
    gcs: tuple[Any, list[str]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fs, opts = gcs
    url = f"gs://{BUCKET}/fleet/{SESSION.name}"
    args = ["--no-rrd", "-q"]
    assert main(["analyze", str(SESSION), "--out", str(tmp_path / "local"), *args]) == 0
    capsys.readouterr()
    assert main(["analyze", url, "--out", f"gs://{BUCKET}/reports/p02", *args, *opts]) == 0
    assert f"{url}: read 0.37 of 0.37 MiB (100.0 %)" in capsys.readouterr().err
    fs.invalidate_cache()
    keys = sorted(k.rsplit("/", 1)[1] for k in fs.ls(f"{BUCKET}/reports/p02"))
    assert keys == sorted(p.name for p in (tmp_path / "local").iterdir())  # no temporary key
    got = fs.cat_file(f"{BUCKET}/reports/p02/events.csv")
    assert got == (tmp_path / "local" / "events.csv").read_bytes()
    blocks = ["--block-seconds", "2"]
    assert main(["analyze", str(SESSION), "--out", str(tmp_path / "lb"), *args, *blocks]) == 0
    assert main(["analyze", url, "--out", str(tmp_path / "ub"), *args, *blocks, *opts]) == 0
    assert "analyzed in blocks of 2 s" in capsys.readouterr().err
    want = (tmp_path / "lb" / "events.csv").read_bytes()
    assert (tmp_path / "ub" / "events.csv").read_bytes() == want
