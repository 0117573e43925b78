"""Robot descriptions kept as xacro (``.urdf.xacro``, ``.xacro``), expanded with the
``xacro`` package in a child process that is bounded in time, memory and output.

A xacro file is a program: ``$(eval …)`` runs Python expressions (xacro's own sandbox: no
builtins, no dunder names), includes read other files, ``$(find NAME)`` asks for a package
folder. Here ``$(find)`` resolves through ``--package-path``/``ROS_PACKAGE_PATH`` only,
``$(env …)`` is refused (``$(optenv NAME DEFAULT)`` gives its default: a description should
not depend on the caller's environment), DOCTYPE and ENTITY declarations are refused in
every file read, and the child gets ``TIMEOUT_S`` of wall time and ``MEMORY_BYTES`` of
address space, so an expression like ``10**10**10`` ends as one error line, not a hung run.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path

from ftlog.dynamics.urdf import DTD_DECLARATION, MAX_URDF_BYTES
from ftlog.errors import ModelError

__all__ = ["MEMORY_BYTES", "TIMEOUT_S", "expand", "is_xacro"]

TIMEOUT_S = 60.0
MEMORY_BYTES = 2 << 30


def is_xacro(path: Path) -> bool:
    """A description to expand (``robot.urdf.xacro``, ``robot.xacro``)."""
    return path.name.lower().endswith(".xacro")


def _limits() -> None:  # pragma: no cover - runs in the child
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))


def expand(path: Path, args: dict[str, str], packages: Sequence[Path]) -> str:
    """The URDF text of xacro file ``path`` with ``NAME:=VALUE`` ``args``.

    Raises
    ------
    ModelError
        One line: what xacro said, or that it ran out of time or memory.
    """
    import subprocess  # only when a xacro is expanded

    # absolute: a package found under a relative --package-path would be taken relative to
    # the including file's folder (its $(find) then names a folder that does not exist)
    job = json.dumps(
        {
            "file": str(path.resolve()),
            "args": args,
            "packages": [str(Path(p).resolve()) for p in packages],
        }
    )
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "ftlog.dynamics.xacro_run", job],
            capture_output=True,
            timeout=TIMEOUT_S,
            preexec_fn=_limits if sys.platform != "win32" else None,
            check=False,
        )
    except subprocess.TimeoutExpired:
        raise ModelError(f"{path}: xacro did not finish within {TIMEOUT_S:g} s") from None
    if proc.returncode != 0:
        lines = [ln for ln in proc.stderr.decode("utf-8", "replace").splitlines() if ln.strip()]
        why = lines[-1] if lines else f"exit code {proc.returncode} (out of memory?)"
        raise ModelError(f"{path}: xacro failed: {why[:300]}")
    if len(proc.stdout) > MAX_URDF_BYTES:
        raise ModelError(f"{path}: xacro wrote more than {MAX_URDF_BYTES} bytes")
    return proc.stdout.decode("utf-8")


def _child(job: dict[str, object]) -> int:  # pragma: no cover - runs in the child
    """Expand one file (the child process' whole work)."""
    try:
        import xacro
        from xacro import substitution_args as sa
    except ImportError:
        print("the xacro package is not installed (pip install xacro)", file=sys.stderr)
        return 1
    from ftlog.dynamics.resources import find_package

    packages = [Path(str(p)) for p in job["packages"]]  # type: ignore[attr-defined]

    def find(pkg: str) -> str:
        folder = find_package(pkg, packages)
        if folder is None:
            raise xacro.XacroException(
                f"$(find {pkg}): no such package under --package-path or ROS_PACKAGE_PATH"
            )
        return str(folder)

    def no_env(name: str) -> str:
        raise xacro.XacroException(f"$(env {name}) is not allowed in a robot description")

    sa._eval_find = find
    sa._eval_env = no_env
    sa._eval_optenv = lambda name, default="": default
    parse = xacro.parse

    def checked(inp: object, filename: str | None = None) -> object:
        if inp is None and filename is not None:
            data = Path(xacro.os.path.join(xacro.root_dir, filename)).read_bytes()
            if len(data) > MAX_URDF_BYTES:
                raise xacro.XacroException(f"{filename}: larger than {MAX_URDF_BYTES} bytes")
            if DTD_DECLARATION.search(data):
                raise xacro.XacroException(f"{filename}: a DOCTYPE or ENTITY declaration")
            inp = data.decode("utf-8")
        return parse(inp, filename)

    xacro.parse = checked
    args = {str(k): str(v) for k, v in dict(job["args"]).items()}  # type: ignore[call-overload]
    try:
        doc = xacro.process_file(str(job["file"]), mappings=args)
    except Exception as exc:
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    sys.stdout.write(doc.toxml())
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(_child(json.loads(sys.argv[1])))
