"""An analysis in an interpreter of its own, for what a fresh process imports."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path


def modules_after_analyze(session: Path, out: Path, *flags: str, prefix: str) -> list[str]:
    """The modules of ``prefix`` (its top-level name) that ``ftlog analyze session --out out
    flags…`` leaves imported in a fresh interpreter, sorted."""
    args = ["analyze", str(session), "--out", str(out), *flags, "-q"]
    code = (
        "import sys; from ftlog.cli.main import main; "
        f"main({args!r}); "
        f"print(sorted(m for m in sys.modules if m.split('.')[0] == {prefix!r}))"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    found: list[str] = ast.literal_eval(run.stdout.strip().splitlines()[-1])
    return found
