"""The lines of action's points: many contacts fitted at once as each alone, and the
jackknife from block sums against replicates refitted by ``numpy.linalg.lstsq``."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ftlog.contact.lines import (
    JACKKNIFE_BLOCKS,
    LineSet,
    block_jackknife,
    fit_line_sets,
    fit_points_full,
    with_jackknife,
)
from ftlog.contact.localize import (
    ContactFrames,
    LocalizeSettings,
    _turns,
    localize,
    localize_many,
    turning,
)
from ftlog.dynamics.model import build_model
from ftlog.dynamics.rnea import link_poses
from ftlog.dynamics.urdf import parse_urdf
from ftlog.sim.scenarios import bundled_urdf


def _contact(rng: np.random.Generator, k: int, nb: int = 4, turn: float = 0.4) -> LineSet:
    """A push at a point fixed in body 1 of ``nb`` moving bodies, ``k`` frames, with 0.2 N
    and 0.01 N·m of noise."""
    s = np.linspace(0.0, 1.0, k)
    rot = (
        Rotation.from_rotvec((s[None, :, None] * rng.normal(size=(nb, 1, 3))).reshape(-1, 3))
        .as_matrix()
        .reshape(nb, k, 3, 3)
    )
    trans = rng.normal(size=(nb, 1, 3)) * 0.3 + s[None, :, None] * rng.normal(size=(nb, 1, 3)) * 0.1
    f = 20.0 * np.stack([np.cos(turn * s), np.sin(turn * s), 0.5 + s], axis=1)
    p = rot[1] @ np.array([0.03, -0.02, 0.25]) + trans[1]
    m = np.cross(p, f)
    return LineSet(f + rng.normal(0, 0.2, f.shape), m + rng.normal(0, 0.01, m.shape), rot, trans)


def test_contacts_fitted_together_are_fitted_as_alone() -> None:
    """Contacts of 5–300 frames (several padded lengths, one batch holding several),
    offsets given to some: each result bit for bit what the contact gets alone."""
    rng = np.random.default_rng(3)
    sets = [_contact(rng, k) for k in (5, 40, 33, 64, 40, 300, 18, 17, 200)]
    sets = [
        LineSet(s.force, s.moment, s.rot, s.trans, (0.05, 0.003) if i % 3 == 0 else None)
        for i, s in enumerate(sets)
    ]
    together = fit_line_sets(sets, 0.2, 0.01, 2.0)
    for s, got in zip(sets, together, strict=True):
        (alone,) = fit_line_sets([s], 0.2, 0.01, 2.0)
        for a, b in zip(got.fit, alone.fit, strict=True):
            if a is not None:
                np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(got.common, alone.common)


def test_a_contact_that_cannot_be_fitted_leaves_the_others_as_alone() -> None:
    """A NaN in one contact's lines: its candidates NaN, the batch's others as alone."""
    rng = np.random.default_rng(1)
    good, bad = _contact(rng, 40), _contact(rng, 40)
    f = bad.force.copy()
    f[3] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = fit_line_sets([good, LineSet(f, bad.moment, bad.rot, bad.trans)], 0.2, 0.01, 2.0)
    assert np.isnan(got[1].fit.p).all() and np.isinf(got[1].fit.residual_m).all()
    (alone,) = fit_line_sets([good], 0.2, 0.01, 2.0)
    np.testing.assert_array_equal(got[0].fit.p, alone.fit.p)
    np.testing.assert_array_equal(got[0].fit.cov, alone.fit.cov)


def test_padding_leaves_a_fit_as_it_is() -> None:
    """A contact's frames padded and masked give its unpadded fit (to rounding)."""
    rng = np.random.default_rng(5)
    s = _contact(rng, 50)
    plain = fit_points_full(s.force, s.moment, s.rot, s.trans, 0.2, 0.01)
    (padded,) = fit_line_sets([s], 0.2, 0.01, 2.0)
    np.testing.assert_allclose(padded.fit.p, plain.p, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(padded.fit.chi2, plain.chi2, rtol=1e-9)
    np.testing.assert_array_equal(padded.fit.dof, plain.dof)


def _replicates(s: LineSet, sigma_f: float) -> np.ndarray:
    """The jackknife by its definition: each block left out through
    :func:`fit_points_full`'s mask, refitted with one reweighting, one replicate a call."""
    k, nb = s.frames, s.rot.shape[0]
    edges = np.linspace(0, k, JACKKNIFE_BLOCKS + 1).round().astype(int)
    out = np.empty((nb, 3, 3))
    for b in range(nb):
        reps = []
        for j in range(JACKKNIFE_BLOCKS):
            keep = np.ones(k, bool)
            keep[edges[j] : edges[j + 1]] = False
            fit = fit_points_full(
                s.force,
                s.moment,
                s.rot[b : b + 1],
                s.trans[b : b + 1],
                sigma_f,
                0.01,
                1,
                mask=keep[None],
            )
            reps.append(fit.p[0])
        dev = np.array(reps) - np.mean(reps, axis=0)
        out[b] = (JACKKNIFE_BLOCKS - 1) / JACKKNIFE_BLOCKS * dev.T @ dev
    return out


def _rows(s: LineSet) -> tuple[np.ndarray, ...]:
    nb, k = s.rot.shape[:2]
    return (
        np.broadcast_to(s.force, (nb, k, 3)),
        np.broadcast_to(s.moment, (nb, k, 3)),
        s.rot,
        s.trans,
        np.ones((nb, k), bool),
    )


@pytest.mark.parametrize("k", [18, 37, 240])
def test_the_jackknife_is_its_replicates_refitted_one_at_a_time(k: int) -> None:
    rng = np.random.default_rng(k)
    s = _contact(rng, k, nb=3)
    got = block_jackknife(*_rows(s), 0.2, 0.01, JACKKNIFE_BLOCKS)
    np.testing.assert_allclose(got, _replicates(s, 0.2), rtol=1e-8, atol=1e-18)


def test_the_jackknife_without_force_noise_is_least_squares_left_out_by_block() -> None:
    """Without force noise every frame weighs alike (1/σ_m): each replicate is the
    least-squares point of the frames outside its block, by ``numpy.linalg.lstsq``."""
    rng = np.random.default_rng(9)
    k = 90
    s = _contact(rng, k, nb=2)
    got = block_jackknife(*_rows(s), 0.0, 0.01, JACKKNIFE_BLOCKS)
    edges = np.linspace(0, k, JACKKNIFE_BLOCKS + 1).round().astype(int)
    for b in range(2):
        a = np.einsum("kij,kjl->kil", -_skew(s.force), s.rot[b])
        rhs = s.moment - np.cross(s.trans[b], s.force)
        reps = []
        for j in range(JACKKNIFE_BLOCKS):
            keep = np.r_[0 : edges[j], edges[j + 1] : k]
            reps.append(
                np.linalg.lstsq(a[keep].reshape(-1, 3), rhs[keep].reshape(-1), rcond=None)[0]
            )
        dev = np.array(reps) - np.mean(reps, axis=0)
        want = (JACKKNIFE_BLOCKS - 1) / JACKKNIFE_BLOCKS * dev.T @ dev
        np.testing.assert_allclose(got[b], want, rtol=1e-7, atol=1e-16)


def test_padded_frames_leave_the_jackknife_as_it_is() -> None:
    rng = np.random.default_rng(6)
    s = _contact(rng, 50, nb=2)
    f, m, r, t, v = _rows(s)
    pad = 14

    def grow(x: np.ndarray) -> np.ndarray:
        return np.concatenate((x, np.repeat(x[:, :1], pad, axis=1)), axis=1)

    vp = np.concatenate((v, np.zeros((2, pad), bool)), axis=1)
    got = block_jackknife(grow(f), grow(m), grow(r), grow(t), vp, 0.2, 0.01)
    np.testing.assert_allclose(got, block_jackknife(f, m, r, t, v, 0.2, 0.01), rtol=1e-9)


def test_with_jackknife_widens_only_where_the_jackknife_is_larger() -> None:
    """Batched against the definition, candidate by candidate: the covariance in its own
    metric, each axis grown to the jackknife's where that is larger."""
    rng = np.random.default_rng(2)
    m = rng.normal(size=(6, 3, 3))
    cov = m @ m.transpose(0, 2, 1) + 0.1 * np.eye(3)
    j = rng.normal(size=(6, 3, 3))
    jack = j @ j.transpose(0, 2, 1)
    jack[4] = np.nan  # none: left as it is
    out, growth = with_jackknife(cov, jack)
    for i in range(6):
        if i == 4:
            np.testing.assert_array_equal(out[i], cov[i])
            assert growth[i] == 1.0
            continue
        lam, vec = np.linalg.eigh(cov[i])
        root = vec * np.sqrt(lam)
        inv = np.linalg.inv(root)
        mu, v = np.linalg.eigh(inv @ jack[i] @ inv.T)
        np.testing.assert_allclose(out[i], root @ (v * np.maximum(mu, 1)) @ v.T @ root.T, rtol=1e-9)
        assert growth[i] == pytest.approx(max(1.0, mu[-1]))


def test_turning_and_directions_batched_as_one_at_a_time() -> None:
    rng = np.random.default_rng(4)
    k = 120
    rots = Rotation.random(4 * k, random_state=1).as_matrix().reshape(4, k, 3, 3)
    rots[0] = np.eye(3)  # a body that does not turn: only the push's own turn
    force = 5.0 * np.stack([np.ones(k), np.linspace(0, 0.1, k), np.ones(k)], 1)
    force += rng.normal(0, 0.2, force.shape)
    got, d = turning(rots, force, 0.2)
    assert list(got) == [_turns(r, force, 0.2) for r in rots]
    for r, di in zip(rots, d, strict=True):
        u = np.einsum("kji,kj->ki", r, force)
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        np.testing.assert_allclose(di, u.sum(0) / np.linalg.norm(u.sum(0)), rtol=1e-12)


def test_localize_many_is_localize_one_at_a_time() -> None:
    """A session's contacts on a moving UR5 localized together: each as alone."""
    model = build_model(parse_urdf(bundled_urdf("ur5_ft.urdf")), "ft_sensor")
    rng = np.random.default_rng(8)
    contacts = []
    for i, k in enumerate((60, 150, 1, 90)):
        t = np.linspace(0, 0.3, k)
        q = np.array([0.2, -1.3, 1.5, -1.4, -1.5, 0.3]) + np.outer(t, rng.normal(size=6))
        link = ["forearm_link", "upper_arm_link", "wrist_2_link", "forearm_link"][i]
        r, tr = link_poses(model, q, [link])[link]
        force = np.column_stack([30 * np.cos(3 * t), 30 * np.sin(3 * t), np.full(k, 40.0)])
        moment = np.cross(np.einsum("kij,j->ki", r, [0.04, 0.0, 0.1]) + tr, force)
        force = force + rng.normal(0, 0.2, force.shape)
        contacts.append(ContactFrames(q, force, moment, k // 2, (0.1, 0.005)))
    many = localize_many(model, contacts, LocalizeSettings())
    assert many[2].reason == "fewer than two loaded frames"
    for c, got in zip(contacts, many, strict=True):
        one = localize(model, c.q, c.force, c.moment, c.peak, LocalizeSettings(), offset=c.offset)
        assert (got.link, got.reason, got.localized) == (one.link, one.reason, one.localized)
        np.testing.assert_array_equal(got.p_sensor, one.p_sensor)
        assert got.r95_m == one.r95_m or (np.isnan(got.r95_m) and np.isnan(one.r95_m))


def _skew(v: np.ndarray) -> np.ndarray:
    z = np.zeros(len(v))
    return np.stack(
        [
            np.stack([z, -v[:, 2], v[:, 1]], 1),
            np.stack([v[:, 2], z, -v[:, 0]], 1),
            np.stack([-v[:, 1], v[:, 0], z], 1),
        ],
        1,
    )
