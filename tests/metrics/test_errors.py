"""The paper's error measures, recomputed from the paper's own table columns."""

from __future__ import annotations

import numpy as np
import pytest

from ftlog.metrics.errors import accuracy_factor, contact_errors

# Table 2 row 1 and Table 3 row 10: collision direction (N), collision position (mm),
# calculation force (N), calculated position (mm), force error (%), position error (%)
ROWS = [
    (
        (-32.0642, 20.4271, 12.4347),
        (204.32, 68.96, 518.46),
        (-31.2463, 19.9976, 13.2315),
        (217.9682, 74.1460, 539.4948),
        1.5330,
        7.100,
    ),
    (
        (-68.4937, -24.6791, -68.5533),
        (234.18, 126.49, 536.18),
        (-70.6343, -23.6394, -69.5181),
        (253.8643, 139.9582, 555.1773),
        1.8862,
        8.7119,
    ),
]
# Table 2 (experiment 1) and Table 3 (experiment 2) absolute position errors (mm) and
# position errors (%), for Table 4
EXP1 = {
    "x": [13.6582, 12.3447, 12.0356, 11.8735, 10.1763, 9.8927, 9.9384, 7.6438, 8.0791, 6.7913],
    "y": [5.1860, 6.1308, 5.5250, 4.1160, 4.0913, 3.4623, 4.0044, 5.1996, 3.3858, 5.1262],
    "z": [21.0348, 20.0672, 19.1684, 18.6731, 17.6492, 17.4893, 15.3012, 12.0376, 11.9673, 8.7183],
    "D": [7.102, 6.864, 6.541, 6.173, 5.684, 5.493, 5.208, 4.431, 4.173, 3.675],
}
EXP2 = {
    "x": [0.4327, 1.3468, 0.4861, 2.6483, 3.4691, 5.3108, 9.6734, 13.4901, 16.0046, 19.6843],
    "y": [0.0436, 0.8467, 2.3791, 2.1673, 2.6481, 6.7691, 11.4937, 11.6348, 18.4937, 13.4682],
    "z": [1.8960, 0.8672, 1.6791, 3.0137, 6.4937, 3.7613, 14.4934, 17.3137, 14.3186, 18.9973],
    "D": [1.5470, 1.7856, 2.3915, 2.8540, 3.9679, 4.8264, 7.5780, 7.7792, 8.5263, 8.7119],
}
TABLE4 = {
    "x": (5.0584, 49.1524),
    "y": (0.8656, 40.6191),
    "z": (16.5605, 51.3511),
    "D": (1.3672, 8.3715),
}


@pytest.mark.parametrize("row", ROWS)
def test_paper_rows(row: tuple) -> None:  # type: ignore[type-arg]
    fc, pc, fd, pd, force_pct, pos_pct = row
    e = contact_errors(fc, fd, np.array(pc) / 1e3, np.array(pd) / 1e3)
    assert e.pos_pct == pytest.approx(pos_pct, abs=6e-4)
    assert e.force_pct == pytest.approx(force_pct, abs=6e-4)
    np.testing.assert_allclose(e.pos_abs_m, np.abs(np.subtract(pc, pd)) / 1e3)
    assert e.pos_err_m == pytest.approx(np.linalg.norm(np.subtract(pc, pd)) / 1e3)


def test_table2_row1_is_7102() -> None:
    """From the row's own position-error column (13.6582, 5.1860, 21.0348 mm): the paper's
    13.6582 differs from its position columns' 217.9682 − 204.32 = 13.6482 by a typo."""
    fc, pc, fd, _, _, _ = ROWS[0]
    pd = np.add(pc, (13.6582, 5.1860, 21.0348))
    assert round(contact_errors(fc, fd, pc, pd).pos_pct, 3) == 7.102
    assert round(contact_errors(fc, fd, pc, ROWS[0][3]).pos_pct, 3) == 7.100


def test_table3_row10_is_8712() -> None:
    fc, pc, fd, pd, _, _ = ROWS[1]
    assert round(contact_errors(fc, fd, pc, pd).pos_pct, 3) == 8.712


@pytest.mark.parametrize("axis", sorted(TABLE4))
def test_table4_accuracy_factor(axis: str) -> None:
    w1, w2 = TABLE4[axis]
    assert accuracy_factor(EXP1[axis]) == pytest.approx(w1, abs=6e-5)
    assert accuracy_factor(EXP2[axis]) == pytest.approx(w2, abs=6e-5)


def test_accuracy_factor_needs_two() -> None:
    assert np.isnan(accuracy_factor([1.0]))
