"""Screenshots of a session's recording in rerun's web viewer, as a user sees it.

The recording is served by rerun's own CLI (``rerun --serve-web``, on 127.0.0.1 only) and
opened in headless Chromium (Debian's ``chromium``), driven over the DevTools protocol on a
pipe (``--remote-debugging-pipe``: no port, no client library). The viewer is opened once;
for each shot its time cursor is put at one moment through the viewer's own control API
(``window._handle.viewer_control``, the request the JavaScript ``WebViewer.setTime`` sends;
the viewer URL's ``#when=`` fragment did not move it for a proxied recording in 0.41), and
the page is saved as PNG once it has stopped changing.

By default it analyzes the bundled session (``fixtures/moving_6dof.mcap`` with the UR5's
collision meshes, ``--package-path tests/data``) and shoots the 3D view at the peak of two
events, between them, and at the end; then it checks the pictures: the lines of action's
colour is in the 3D view during an event and not between events, and the marks of the
contacts that have ended are there after the first. Run from the repository root::

    python -m tests.viewer_shots --out /tmp/shots

WebGL runs on the software rasterizer: on two busy cores the viewer takes 1–4 minutes to
open and each shot about 30 s, so this is a script, not part of the test suite
(``tests/export/test_view.py`` checks the same from the recording's data). It exits 1 when a
picture does not show what it should.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
WIDTH, HEIGHT = 1600, 900


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rerun() -> str:
    exe = Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else "rerun"


@contextmanager
def served(rrd: Path) -> Iterator[str]:
    """``rrd`` served by ``rerun --serve-web`` on 127.0.0.1; yields the viewer's page URL
    that opens it (without a fragment)."""
    web, grpc = _free_port(), _free_port()
    cmd = [_rerun(), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web),
           "--port", str(grpc), str(rrd)]  # fmt: skip
    with tempfile.TemporaryFile() as log:
        # its own process group: the ``rerun`` script runs the viewer binary as a child
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            yield _wait_served(proc, web, grpc, log)
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)


def _wait_served(proc: subprocess.Popen[bytes], web: int, grpc: int, log: Any) -> str:
    """The page URL once the web viewer's port answers."""
    deadline = time.monotonic() + 30
    while True:
        try:
            socket.create_connection(("127.0.0.1", web), timeout=1).close()
            break
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                log.seek(0)
                raise RuntimeError(f"rerun --serve-web failed: {log.read().decode()}") from None
            time.sleep(0.2)
    return f"http://127.0.0.1:{web}/?url=" + quote(f"rerun+http://127.0.0.1:{grpc}/proxy", "")


class Browser:
    """Headless Chromium over the DevTools protocol on a pipe (fds 3 and 4 of the child)."""

    def __init__(self, chromium: str) -> None:
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()

        def fds() -> None:  # the child reads commands on fd 3, writes answers on fd 4
            r, w = os.dup(to_child_r), os.dup(from_child_w)  # (either may be 3 or 4)
            os.dup2(r, 3)
            os.dup2(w, 4)

        self.profile = tempfile.mkdtemp(prefix="ftlog-shots-")
        cmd = [chromium, "--headless", "--no-sandbox", "--remote-debugging-pipe",
               "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
               f"--window-size={WIDTH},{HEIGHT}", f"--user-data-dir={self.profile}",
               "--no-first-run", "--disable-extensions", "about:blank"]  # fmt: skip
        self.proc = subprocess.Popen(
            cmd,
            preexec_fn=fds,
            close_fds=False,  # (the child's fds 3 and 4 are made after close_fds would run)
            stdout=subprocess.DEVNULL,
            stderr=None if os.environ.get("FTLOG_SHOTS_DEBUG") else subprocess.DEVNULL,
        )
        os.close(to_child_r)
        os.close(from_child_w)
        self._buf = b""
        self._id = 0
        targets = self.call("Target.getTargets")["targetInfos"]
        page = next(t for t in targets if t["type"] == "page")
        self.session = self.call("Target.attachToTarget", targetId=page["targetId"], flatten=True)[
            "sessionId"
        ]
        self.call("Page.enable", session=True)
        self.call(
            "Emulation.setDeviceMetricsOverride",
            session=True,
            width=WIDTH,
            height=HEIGHT,
            deviceScaleFactor=1,
            mobile=False,
        )

    def call(self, method: str, session: bool = False, **params: Any) -> dict[str, Any]:
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        os.write(self._to_child, json.dumps(msg).encode() + b"\0")
        while True:
            while b"\0" not in self._buf:
                chunk = os.read(self._from_child, 1 << 20)
                if not chunk:
                    raise RuntimeError("chromium closed the pipe")
                self._buf += chunk
            raw, self._buf = self._buf.split(b"\0", 1)
            ans = json.loads(raw)
            if ans.get("id") == self._id:
                if "error" in ans:
                    raise RuntimeError(f"{method}: {ans['error']}")
                return ans.get("result", {})  # type: ignore[no-any-return]

    def screenshot(self) -> bytes:
        data = self.call("Page.captureScreenshot", session=True, format="png")["data"]
        return base64.b64decode(data)

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript ``expression`` in the page (awaited when a promise)."""
        ans = self.call(
            "Runtime.evaluate",
            session=True,
            expression=expression,
            awaitPromise=True,
            returnByValue=True,
        )
        if "exceptionDetails" in ans:
            raise RuntimeError(f"{expression}: {ans['exceptionDetails']}")
        return ans["result"].get("value")

    def settled(self, settle_s: float = 4.0, timeout_s: float = 300.0) -> bytes:
        """A PNG of the page once two shots ``settle_s`` apart are the same."""
        deadline = time.monotonic() + timeout_s
        last = b""
        while True:
            time.sleep(settle_s)
            png = self.screenshot()
            if png == last or time.monotonic() > deadline:
                return png
            last = png

    def open(self, url: str) -> None:
        """Open the viewer page ``url`` and wait until it has drawn the recording."""
        self.call("Page.navigate", session=True, url=url)
        deadline = time.monotonic() + 300
        while not self.evaluate("typeof window._handle === 'object'"):
            if time.monotonic() > deadline:
                raise RuntimeError("the viewer did not start")
            time.sleep(1)
        self.settled()

    def key(self, key: str, code: str, vk: int) -> None:
        """Press and release one key in the page."""
        for kind in ("keyDown", "keyUp"):
            self.call(
                "Input.dispatchKeyEvent",
                session=True,
                type=kind,
                key=key,
                code=code,
                windowsVirtualKeyCode=vk,
            )

    def pause(self, t_ns: int) -> None:
        """Stop the playback: the viewer follows the stream as it loads and plays on from
        where its cursor is put, so put it at ``t_ns`` and press space (play/pause)."""
        self.set_time(t_ns)
        self.key(" ", "Space", 32)
        time.sleep(2)

    def set_time(self, t_ns: int, timeline: str = "time") -> None:
        """Put the viewer's time cursor at ``t_ns`` on ``timeline`` (paused), through the
        viewer's control API (``WebHandle.viewer_control``, a ``ViewerControlRequest``)."""
        request = set_time_cursor_request(timeline, t_ns)
        self.evaluate(
            "window._handle.viewer_control(new Uint8Array(["
            + ",".join(map(str, request))
            + "])).then(r => r.length)"
        )

    def close(self) -> None:
        with suppress(RuntimeError, OSError):
            self.call("Browser.close")
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        os.close(self._to_child)
        os.close(self._from_child)
        shutil.rmtree(self.profile, ignore_errors=True)


def _varint(n: int) -> bytes:
    n &= (1 << 64) - 1  # int64 as protobuf sends it
    out = bytearray()
    while True:
        b, n = n & 0x7F, n >> 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _field(number: int, payload: bytes | int) -> bytes:
    """One protobuf field: a varint, or a length-delimited payload."""
    if isinstance(payload, int):
        return _varint(number << 3) + _varint(payload)
    return _varint(number << 3 | 2) + _varint(len(payload)) + payload


def set_time_cursor_request(timeline: str, t: int) -> bytes:
    """An encoded ``ViewerControlRequest`` whose ``set_time_cursor`` (6) moves the cursor to
    ``t`` on ``timeline`` (rerun's ``viewer_control.proto``: ``SetTimeCursorRequest`` with
    ``Timeline timeline = 2`` and ``TimelineTime time = 3``; it leaves the playback as it
    is, see :meth:`Browser.pause`)."""
    seek = _field(2, _field(1, timeline.encode())) + _field(3, _field(1, int(t)))
    return _field(6, seek)


@dataclass
class Shot:
    name: str
    t_ns: int
    what: str


def shots_of(events_csv: Path) -> list[Shot]:
    """The moments to show: the peaks of the first two events, between them, the end."""
    import polars as pl

    ev = pl.read_csv(events_csv).sort("t_start_ns")
    rows = ev.to_dicts()
    out = [
        Shot("event_0_peak", rows[0]["t_peak_ns"], f"at event {rows[0]['event_id']}'s peak"),
    ]
    if len(rows) > 1:
        mid = (rows[0]["t_end_ns"] + rows[1]["t_start_ns"]) // 2
        out.append(Shot("between_0_1", mid, "between the first two events"))
        out.append(
            Shot("event_1_peak", rows[1]["t_peak_ns"], f"at event {rows[1]['event_id']}'s peak")
        )
    last = max(r["t_end_ns"] for r in rows)
    out.append(Shot("after_last", last + 1_000_000_000, "1 s after the last event's end"))
    return out


def count_colour(png: Path, rgb: tuple[int, int, int], tol: int = 40) -> int:
    """Pixels of ``png`` within ``tol`` of ``rgb`` in the 3D view (the left 55 % of the
    page below its top bar and above the time panel)."""
    from matplotlib.image import imread

    img = (imread(png)[..., :3] * 255).astype(int)
    h, w = img.shape[:2]
    view = img[int(0.06 * h) : int(0.75 * h), : int(0.55 * w)]
    return int((np.abs(view - np.array(rgb)).max(axis=2) <= tol).sum())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, required=True, help="folder for the PNGs")
    p.add_argument("--session", type=Path, default=ROOT / "fixtures" / "moving_6dof.mcap")
    p.add_argument("--package-path", type=Path, default=ROOT / "tests" / "data")
    p.add_argument("--chromium", default=shutil.which("chromium") or "chromium")
    p.add_argument("--no-check", action="store_true", help="only save the pictures")
    args = p.parse_args(argv)
    from ftlog.cli.main import main as ftlog_main
    from ftlog.export.rrd import LINES_RGBA, MARK_RGBA

    args.out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="ftlog-shots-"))
    try:
        rc = ftlog_main(["analyze", str(args.session), "--out", str(work), "-q",
                         "--package-path", str(args.package_path)])  # fmt: skip
        if rc not in (0, 3):
            return rc
        shots = shots_of(work / "events.csv")
        browser = Browser(args.chromium)
        try:
            with served(work / "session.rrd") as page:
                t = time.monotonic()
                browser.open(page)
                browser.pause(shots[0].t_ns)
                print(f"viewer opened ({time.monotonic() - t:.0f} s)")
                for s in shots:
                    t = time.monotonic()
                    browser.set_time(s.t_ns)
                    (args.out / f"{s.name}.png").write_bytes(browser.settled())
                    print(f"{s.name}.png: {s.what} ({time.monotonic() - t:.0f} s)")
        finally:
            browser.close()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if args.no_check:
        return 0
    failed = []
    for s in shots:
        png = args.out / f"{s.name}.png"
        lines = count_colour(png, LINES_RGBA[:3])
        marks = count_colour(png, MARK_RGBA[:3])
        print(f"{s.name}: {lines} px of the lines of action, {marks} px of the ended contacts")
        during = s.name.startswith("event_")
        if during != (lines > 200):
            failed.append(f"{s.name}: lines of action {'missing' if during else 'shown'}")
        if s.name != "event_0_peak" and marks < 20:
            failed.append(f"{s.name}: no mark of the contacts that have ended")
    for f in failed:
        print("FAILED", f)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
