"""``ftlog batch``: many sessions in one command, on a local process pool or a Dask cluster.

One code path: :func:`analyze_one` is a pure function of (session, output folder, options)
that writes the session's outputs and returns a small summary; the local pool and Dask both
map it over the sessions. A manifest (``OUT/manifest.jsonl``) records every finished session
with its content hash, the ftlog version and the options, so a rerun skips what is done; a
session that fails is recorded with its error and does not stop the batch.

The manifest is a journal: one JSON line appended per finished session (rewriting a whole
JSON document after each one is quadratic: 17 s of the batch process's time for 500
sessions), the last line of a session winning. A batch killed while appending leaves at
most a partial last line, which the next run ignores (that session is redone); a finished
batch compacts the journal to one line per session, atomically.

On a cluster, every worker must see the sessions and the output folder at the same paths
(a shared file system), or they are URLs of an object store (``s3://bucket/fleet/``): each
worker then reads its sessions from the store and writes its outputs there itself (nothing
goes through the batch process but the summaries), and the manifest is kept in the store,
one object per finished session beside ``manifest.jsonl``.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ftlog import __version__
from ftlog.errors import FtlogError
from ftlog.export.atomic import write_text
from ftlog.io.paths import is_recording, recordings_in
from ftlog.storage.url import is_url, redact
from ftlog.storage.url import join as url_join
from ftlog.storage.url import stem as url_stem

Progress = Callable[[str], None]


class BatchError(FtlogError):
    """A batch cannot start (no session, bad folder, no scheduler)."""


def find_sessions(inputs: Iterable[str | Path]) -> list[Path | str]:
    """Sessions named, or found in named folders: ``*.mcap``, ``*.bag``, ROS 2 bag folders,
    and folders holding the several files of one session (split bags, or joints and wrench
    recorded apart: read together, see :func:`ftlog.io.session.session_files`)."""
    out: list[Path | str] = []
    for item in inputs:
        if is_url(item):
            from ftlog.storage.sessions import find_urls

            out += find_urls(str(item))
            continue
        p = Path(item)
        if p.is_dir() and not (p / "metadata.yaml").exists():
            out += sorted(
                q for q in p.iterdir() if is_recording(q) or (q.is_dir() and recordings_in(q))
            )
        elif p.exists():
            out.append(p)
        else:
            raise BatchError(f"{p}: no such session or folder")
    if not out:
        raise BatchError("no session to analyze (looked for *.mcap, *.bag and ROS 2 bag folders)")
    return out


def content_hash(p: Path | str) -> str:
    """sha256 of a session file, or of every file of a bag folder; of a URL, of the
    objects' names, sizes and checksums (ETags) as the store gives them (nothing read)."""
    if is_url(p):
        from ftlog.storage.remote import identity

        return identity(str(p))
    p = Path(p)
    h = hashlib.sha256()
    files = [p] if p.is_file() else sorted(q for q in p.rglob("*") if q.is_file())
    for f in files:
        h.update(f.name.encode())
        with open(f, "rb") as fh:
            while block := fh.read(1 << 20):
                h.update(block)
    return h.hexdigest()


MANIFEST = "manifest.jsonl"


def read_manifest(path: Path) -> dict[str, dict[str, Any]]:
    """The manifest's entries by session stem (the last line of a stem wins; lines that do
    not parse, such as a batch killed mid-append leaves, are skipped)."""
    entries: dict[str, dict[str, Any]] = {}
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return entries
    for line in text.splitlines():
        try:
            e = json.loads(line)
        except ValueError:
            continue
        if (
            isinstance(e, dict)
            and isinstance(e.get("stem"), str)
            and isinstance(e.get("summary"), dict)
        ):
            entries[e["stem"]] = e
    return entries


def _manifest_line(entry: dict[str, Any]) -> str:
    return json.dumps(entry, default=str, separators=(",", ":")) + "\n"


def batch_options(
    settings: dict[str, Any], rrd: bool = True, figures: bool = False
) -> dict[str, Any]:
    """A batch's options: the analysis' settings (:func:`ftlog.option_schema.settings`)
    and what each session writes (``figures`` only when True: without it, the options' key
    in the manifest stays as it was)."""
    out = {**settings, "rrd": rrd}
    if figures:
        out["figures"] = True
    return out


def options_key(options: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(options, sort_keys=True, default=str).encode()).hexdigest()


def _watch(parent: int) -> None:
    """End this worker when the batch process is gone (killed: it could not shut us down)."""
    while True:
        time.sleep(1.0)
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            os._exit(1)
        except PermissionError:
            pass


def _warm(threads: int | None = None, parent: int | None = None, rrd: bool = True) -> None:
    """Worker initializer: ``threads`` per worker for ftlog's block loops and the libraries'
    own pools (polars, BLAS), a watch on the batch process ``parent``, then the imports the
    analysis needs before the first session (rerun's native module only with ``rrd``)."""
    global _POOL_WORKER
    _POOL_WORKER = True
    if parent is not None:
        import threading

        threading.Thread(target=_watch, args=(parent,), daemon=True, name="ftlog-watch").start()
    if threads is not None:
        for var in (
            "FTLOG_THREADS",
            "POLARS_MAX_THREADS",
            "OPENBLAS_NUM_THREADS",
            "OMP_NUM_THREADS",
        ):
            os.environ.setdefault(var, str(threads))
    if rrd:
        import rerun_bindings  # noqa: F401


_POOL_WORKER = False  # set by _warm: this process is a worker of ftlog's own pool


def _single_threaded() -> bool:
    """Whether this process runs one thread only, native threads included (Linux)."""
    try:
        return len(os.listdir("/proc/self/task")) == 1
    except OSError:
        return False


def _start_method() -> str:
    """``fork`` from a process that runs one thread only (``ftlog batch``'s own: it imports
    nothing that starts one), which saves each worker a fresh interpreter and 0.1 s;
    otherwise ``forkserver`` (a process whose thread pools, polars' or BLAS', have run can
    deadlock a child it forks); ``spawn`` off Linux."""
    if sys.platform != "linux":
        return "spawn"
    return "fork" if _single_threaded() else "forkserver"


def _noop() -> None:
    """A task that only makes the pool start a worker."""


def analyze_one(
    session: str, out_dir: str, options: dict[str, Any], storage: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Analyze one session into ``out_dir`` and return its summary (never raises for a bad
    session: the error is in the summary). ``storage``: the storage options of URLs."""
    from ftlog.storage.url import using

    with using(storage):
        return _analyze_one(session, out_dir, options)


def _analyze_one(session: str, out_dir: str, options: dict[str, Any]) -> dict[str, Any]:
    from ftlog.export.session import analyze_to
    from ftlog.options import from_settings

    t0 = time.perf_counter()
    base: dict[str, Any] = {"session": session, "out": out_dir}
    if _POOL_WORKER:  # a process of ours: the heap policy for this session's size
        from ftlog.heap import session_bytes, tune_heap

        tune_heap(session_bytes([session]))
    try:
        from ftlog.storage.outputs import output_dir

        base["sha256"] = content_hash(session if is_url(session) else Path(session))
        opts = dict(options)
        rrd = bool(opts.pop("rrd", True))
        figs = bool(opts.pop("figures", False))
        with output_dir(out_dir) as local:
            a = analyze_to(session, local, from_settings(opts), rrd=rrd, figures=figs)
    except FtlogError as exc:
        return {
            **base,
            "status": "error",
            "error": redact(str(exc)),
            "seconds": time.perf_counter() - t0,
        }
    except Exception as exc:  # a bug: still a row of the report, not a dead batch
        return {
            **base,
            "status": "error",
            "error": redact(f"internal error ({type(exc).__name__}: {exc})"),
            "seconds": time.perf_counter() - t0,
        }
    contacts = []
    if a.scores.score is not None:
        for c in a.scores.score.contacts:
            e = c.errors
            contacts.append(
                {
                    "link": c.truth["link"],
                    "found": c.event_id is not None,
                    "link_ok": c.link_ok,
                    "force_n": c.truth["peak_force_n"],
                    "distance_m": math.hypot(*c.truth["p_sensor_m"]),
                    "pos_err_m": None if e is None else e.pos_err_m,
                    "pos_pct": None if e is None else e.pos_pct,
                    "force_pct": None if e is None else e.force_pct,
                    "dp_m": None if e is None else [float(x) for x in e.pos_abs_m],
                }
            )
    med = a.scores.score.medians() if a.scores.score is not None else {}
    return {
        **base,
        "status": "ok",
        "robot": a.robot.model.urdf.name,
        "sensor": a.robot.model.sensor,
        "duration_s": (a.recording.end_ns - a.recording.start_ns) * 1e-9,
        "events": len(a.localization.events),
        "localized": sum(e.loc.localized for e in a.localization.events),
        "residual_rms_n": a.compensation.residual.force_rms_n,
        "residual_rms_nm": a.compensation.residual.moment_rms_nm,
        "contacts": contacts,
        "found": a.scores.score.n_found if a.scores.score is not None else None,
        "false_events": len(a.scores.score.false_events) if a.scores.score is not None else None,
        "median_pos_err_m": med.get("pos_err_m"),
        "median_force_pct": med.get("force_pct"),
        "warnings": list(a.warnings),
        "seconds": time.perf_counter() - t0,
    }


@dataclass
class BatchResult:
    """Summaries of every session (done now or before), and which ran now."""

    summaries: list[dict[str, Any]] = field(default_factory=list)
    ran: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [s for s in self.summaries if s.get("status") != "ok"]


def _stems(sessions: list[Path | str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for p in sessions:
        if isinstance(p, str):  # a URL: an object by its suffix, else a prefix
            stem = url_stem(p) if p.endswith((".mcap", ".bag")) else p.rstrip("/").rsplit("/")[-1]
        else:
            stem = p.stem if p.is_file() else p.name
        n = seen.get(stem, 0)
        seen[stem] = n + 1
        out.append(stem if n == 0 else f"{stem}_{n}")
    return out


def run_batch(
    inputs: Iterable[str | Path],
    out: Path | str,
    options: dict[str, Any],
    jobs: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    progress: Progress | None = None,
    storage: dict[str, Any] | None = None,
) -> BatchResult:
    """Analyze every session of ``inputs`` into ``out/<stem>/`` and write the fleet report.

    ``jobs`` worker processes locally (default: the core count), or the Dask cluster at
    ``scheduler`` (``tcp://host:8786``), or an existing ``client``. Sessions and ``out``
    may be URLs; ``storage``: their storage options (given to the workers, recorded
    nowhere).
    """
    say = progress or (lambda _m: None)
    sessions = find_sessions(inputs)
    from ftlog.storage import journal as store

    url = str(out) if is_url(out) else None  # the outputs and the manifest in a store
    out = Path(out) if url is None else Path(".")
    manifest_path = out / MANIFEST
    if url is not None:
        manifest = store.read(url)
    else:
        out.mkdir(parents=True, exist_ok=True)
        manifest = read_manifest(manifest_path)
    okey = options_key(options)
    stems = _stems(sessions)
    local = client is None and scheduler is None
    pool = None
    if local:
        # workers start (and import the analysis) while the manifest is checked
        workers = max(1, min(jobs or os.cpu_count() or 1, len(sessions)))
        ctx = multiprocessing.get_context(_start_method())
        # the batch's parallelism is its processes: each worker runs single-threaded (threads
        # inside would only contend with the other workers, and --jobs 1 means one core)
        threads = 1
        pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=_warm,
            initargs=(threads, os.getpid(), bool(options.get("rrd", True))),
        )
        # the pool starts workers on submission (from the fork server one per task, forked all
        # at the first): start them now, so that their imports overlap the manifest check below
        for _ in range(workers):
            pool.submit(_noop)
    journal: Any = None
    try:
        todo: list[tuple[Path | str, str, str | None]] = []
        result = BatchResult()
        for p, stem in zip(sessions, stems, strict=True):
            entry = manifest.get(stem)
            # only a session the manifest knows needs its hash here; the others are hashed by
            # their worker, in parallel, while it reads them
            digest = content_hash(p) if entry else None
            if (
                entry
                and entry.get("sha256") == digest
                and entry.get("version") == __version__
                and entry.get("options") == okey
                and entry["summary"].get("status") == "ok"
            ):
                result.skipped.append(stem)
                continue
            todo.append((p, stem, digest))
        say(f"{len(sessions)} sessions: {len(result.skipped)} already done, {len(todo)} to analyze")

        fh: Any
        if url is not None:
            journal = fh = store.Journal(url)
        else:
            try:
                journal = fh = open(manifest_path, "a", encoding="utf-8")  # noqa: SIM115
            except OSError as exc:
                raise BatchError(f"cannot write {manifest_path}: {exc.strerror or exc}") from None
            if fh.tell() and not manifest_path.read_bytes().endswith(b"\n"):
                fh.write("\n")  # end a partial line a killed batch left

        def record(stem: str, digest: str | None, summary: dict[str, Any]) -> None:
            manifest[stem] = {
                "stem": stem,
                "sha256": digest or summary.get("sha256"),
                "version": __version__,
                "options": okey,
                "summary": summary,
            }
            fh.write(_manifest_line(manifest[stem]))
            fh.flush()  # in the file system once the session is done: a kill loses nothing
            result.ran.append(stem)
            status = "ok" if summary["status"] == "ok" else f"failed: {summary['error']}"
            say(f"[{len(result.ran)}/{len(todo)}] {stem}: {status}")

        args = [
            (str(p), url_join(url, stem) if url else str(out / stem), options, storage)
            for p, stem, _ in todo
        ]
        meta = {str(p): (stem, digest) for p, stem, digest in todo}
        if todo and pool is None:
            _run_dask(args, meta, record, client, scheduler)
        elif todo and pool is not None:
            futs = {pool.submit(analyze_one, *a): a[0] for a in args}
            for fut in as_completed(futs):
                stem, digest = meta[futs[fut]]
                record(stem, digest, fut.result())
    finally:
        if journal is not None:
            journal.close()
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    # compact: one line per session, in the sessions' order, then those of earlier batches
    now = set(stems)
    order = [s for s in stems if s in manifest] + [s for s in manifest if s not in now]
    text = "".join(_manifest_line(manifest[s]) for s in order)
    if url is not None:
        store.compact(url, text)
    else:
        write_text(manifest_path, text)
    result.summaries = [manifest[s]["summary"] for s in stems if s in manifest]
    from ftlog.export.fleet import write_fleet_report
    from ftlog.storage.outputs import output_dir

    with output_dir(url or out) as folder:
        write_fleet_report(result.summaries, folder)
    return result


def _run_dask(
    args: list[tuple[str, str, dict[str, Any], dict[str, Any] | None]],
    meta: dict[str, tuple[str, str | None]],
    record: Callable[[str, str | None, dict[str, Any]], None],
    client: Any,
    scheduler: str | None,
) -> None:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise BatchError("--scheduler needs Dask: pip install 'ftlog[dask]'") from None
    own = client is None
    if own:
        try:
            client = Client(scheduler, timeout=30)  # type: ignore[no-untyped-call]
        except (OSError, TimeoutError) as exc:
            raise BatchError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
    try:
        futs = [
            client.submit(analyze_one, *a, key=f"ftlog-{Path(a[1]).name}-{i}", pure=False)
            for i, a in enumerate(args)
        ]
        by_key = {f.key: a[0] for f, a in zip(futs, args, strict=True)}
        for fut in dask_completed(futs):  # type: ignore[no-untyped-call]
            stem, digest = meta[by_key[fut.key]]
            record(stem, digest, fut.result())
    finally:
        if own:
            client.close()
