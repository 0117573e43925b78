"""Shared test helpers."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).parent.parent


def with_base_sensor(
    urdf_text: str, child: str, xyz: str = "0.01 -0.02 0.03", rpy: str = "0.1 -0.2 0.3"
) -> str:
    """Put a massless ``ft_sensor`` root link under ``child`` (the URDF's root) with a
    non-trivial pose, as a base-mounted F/T sensor."""
    extra = (
        '<link name="ft_sensor"/>'
        f'<joint name="ft_sensor_mount" type="fixed"><parent link="ft_sensor"/>'
        f'<child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/></joint>'
    )
    return re.sub(r"(<robot[^>]*>)", lambda m: m.group(1) + extra, urdf_text, count=1)


def run_json_script(script: str, args: list[str], timeout: float) -> dict:  # type: ignore[type-arg]
    """Run ``tests/<script>`` in its own interpreter (from the repository root), assert it
    exits 0, and return the JSON report it prints."""
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).parent / script), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out: dict = json.loads(proc.stdout)  # type: ignore[type-arg]
    return out


def random_states(model, n, rng):  # type: ignore[no-untyped-def]
    """``n`` random joint states (q within limits for prismatic joints, dq, ddq) of a model."""
    nj = model.n_joints
    q = rng.uniform(-np.pi, np.pi, (n, nj))
    for i, jn in enumerate(model.joint_names):
        j = model.urdf.joints[jn]
        if j.type == "prismatic":
            q[:, i] = rng.uniform(j.lower, j.upper, n)
    return q, rng.normal(0, 2.0, (n, nj)), rng.normal(0, 5.0, (n, nj))


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA
