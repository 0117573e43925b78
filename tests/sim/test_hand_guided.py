"""The hand-guided session (issue 35, people holding the robot): what the simulator makes.
ftlog does not yet analyze it well (the noise and the tare are taken from frames the hand
fills); this holds the scenario to its description."""

from __future__ import annotations

import itertools

import numpy as np

from ftlog.sim.scenarios import hand_guided


def test_a_hand_on_the_last_link_for_70_percent_then_16_pushes() -> None:
    spec, _ = hand_guided(seed=7, duration_s=60.0)
    hands = [c for c in spec.contacts if c.duration_s > 5.0]
    pushes = [c for c in spec.contacts if c.duration_s <= 5.0]
    assert len(hands) == 3 and {c.link for c in hands} == {"wrist_3_link"}
    assert abs(sum(c.duration_s for c in hands) / 60.0 - 0.7) < 1e-9
    assert len(pushes) == 16 and all(12.0 <= c.peak_n <= 25.0 for c in pushes)
    ends = [(c.t_start_s, c.t_start_s + c.duration_s) for c in spec.contacts]
    assert all(a[1] <= b[0] for a, b in itertools.pairwise(ends))  # none overlap
    assert ends[-1][1] <= 60.0
    t = np.linspace(0.0, 60.0, 6001)
    for c in hands:  # 6–15 N while held, slowly varying
        inside = (t > c.t_start_s + 0.3) & (t < c.t_start_s + c.duration_s - 0.3)
        mag = np.linalg.norm(c.force(t[inside]), axis=1)
        assert mag.min() >= 5.9 and mag.max() <= 15.0 + 1e-9
        assert np.abs(np.diff(mag)).max() < 0.2  # at most 20 N/s
