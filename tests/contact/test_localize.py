"""Contact localization from lines of action."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ftlog.contact.geometry import _segment_distance, _shape_distance
from ftlog.contact.lines import fit_point, fit_points, skew
from ftlog.contact.localize import LocalizeSettings, _turns, localize
from ftlog.dynamics.model import build_model
from ftlog.dynamics.rnea import link_poses
from ftlog.dynamics.urdf import Geometry, Pose, parse_urdf
from ftlog.sim.scenarios import bundled_urdf


def test_skew_is_cross() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    np.testing.assert_allclose(np.einsum("kij,kj->ki", skew(a), b), np.cross(a, b))


def _lines(p_frame: np.ndarray, rot: np.ndarray, trans: np.ndarray, force: np.ndarray):  # type: ignore[no-untyped-def]
    p = np.einsum("kij,j->ki", rot, p_frame) + trans
    return np.cross(p, force)


def test_segment_distance_against_the_projection() -> None:
    """The distance to a segment in floats against numpy's projection onto it: points beside
    it, beyond either end, on it, and a segment of no length."""
    rng = np.random.default_rng(11)
    for _ in range(300):
        p, a, b = rng.normal(size=(3, 3))
        ab = b - a
        t = float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
        want = float(np.linalg.norm(p - (a + t * ab)))
        assert _segment_distance(p, a, b) == pytest.approx(want, rel=1e-14, abs=1e-15)
    a, b = np.zeros(3), np.array([0.0, 0.0, 0.4])
    assert _segment_distance(np.array([0.3, 0.0, 0.2]), a, b) == pytest.approx(0.3)
    assert _segment_distance(np.array([0.0, 0.0, 0.7]), a, b) == pytest.approx(0.3)
    assert _segment_distance(np.array([0.0, 0.0, -0.5]), a, b) == pytest.approx(0.5)
    assert _segment_distance(np.array([0.0, 0.0, 0.1]), a, b) == 0.0
    assert _segment_distance(np.array([3.0, 4.0, 0.0]), a, a) == pytest.approx(5.0)


@pytest.mark.parametrize(
    ("kind", "size"), [("sphere", (0.1,)), ("box", (0.1, 0.2, 0.3)), ("cylinder", (0.05, 0.4))]
)
def test_shape_distance_against_numpy(kind: str, size: tuple[float, ...]) -> None:
    """The distance to a primitive in floats against the same in numpy arrays, for shapes
    posed anywhere and points inside, near and far (0 inside)."""
    rng = np.random.default_rng(12)
    for _ in range(200):
        r = Rotation.random(random_state=rng).as_matrix()
        t = rng.normal(size=3) * 0.1
        p = t + rng.normal(size=3) * rng.choice([0.01, 0.1, 1.0])
        x = r.T @ (p - t)
        if kind == "sphere":
            want = max(0.0, float(np.linalg.norm(x)) - size[0])
        elif kind == "box":
            want = float(np.linalg.norm(np.maximum(np.abs(x) - np.asarray(size) / 2, 0.0)))
        else:
            radial = max(0.0, float(np.hypot(x[0], x[1])) - size[0])
            want = float(np.hypot(radial, max(0.0, abs(float(x[2])) - size[1] / 2)))
        got = _shape_distance(p, Geometry(kind, Pose(r, t), size))
        assert got == pytest.approx(want, rel=1e-13, abs=1e-15)
    inside = Geometry(kind, Pose(np.eye(3), np.zeros(3)), size)
    assert _shape_distance(np.full(3, 0.01), inside) == 0.0


def test_exact_point_in_a_moving_frame() -> None:
    rng = np.random.default_rng(1)
    k = 50
    rot = Rotation.from_rotvec(np.linspace(0, 0.3, k)[:, None] * [0, 0.6, 0.8]).as_matrix()
    trans = np.linspace([0.1, 0, 0.3], [0.2, 0.05, 0.35], k)
    force = rng.normal(size=(k, 3)) * 5 + [0, 0, 50]
    p = np.array([0.05, -0.02, 0.3])
    # exact lines: no force noise to take off (the fit corrects for the σ_f it is told of)
    got, resid, cond, _sigma = fit_point(
        force, _lines(p, rot, trans, force), rot, trans, 1e-9, 0.01
    )
    np.testing.assert_allclose(got, p, atol=1e-10)
    assert resid < 1e-10 and cond > 0.01


def test_batch_over_bodies_equals_one_at_a_time() -> None:
    rng = np.random.default_rng(4)
    k, nb = 40, 5
    force = rng.normal(size=(k, 3)) * 5 + [0, 0, 50]
    moment = rng.normal(size=(k, 3))
    rots = Rotation.random(nb * k, random_state=2).as_matrix().reshape(nb, k, 3, 3)
    trans = rng.normal(size=(nb, k, 3)) * 0.3
    ps, res, conds, sig = fit_points(force, moment, rots, trans, 0.2, 0.01)
    for b in range(nb):
        p, r, c, s = fit_point(force, moment, rots[b], trans[b], 0.2, 0.01)
        np.testing.assert_allclose(ps[b], p, rtol=1e-12)
        np.testing.assert_allclose([res[b], conds[b], sig[b]], [r, c, s], rtol=1e-12)
    # each body alone through the batch: the same as in company
    p0, *_ = fit_points(force, moment, rots[:1], trans[:1], 0.2, 0.01)
    np.testing.assert_allclose(p0[0], ps[0], rtol=1e-12)


def test_parallel_lines_are_ill_conditioned() -> None:
    k = 20
    rot = np.repeat(np.eye(3)[None], k, axis=0)
    trans = np.zeros((k, 3))
    force = np.tile([0.0, 0.0, 40.0], (k, 1)) * np.linspace(0.5, 1, k)[:, None]
    _, _, cond, _ = fit_point(
        force, _lines(np.array([0.1, 0, 0.2]), rot, trans, force), rot, trans, 0.2, 0.01
    )
    assert cond < 1e-8


def test_localize_picks_the_moving_link() -> None:
    """On a moving UR5 the lines meet only in the true link's frame."""
    model = build_model(parse_urdf(bundled_urdf("ur5_ft.urdf")), "ft_sensor")
    k = 200
    t = np.linspace(0, 0.3, k)
    q = np.array([0.2, -1.3, 1.5, -1.4, -1.5, 0.3]) + np.outer(t, [0.5, -0.4, 0.6, 0.8, -0.7, 0.9])
    r, tr = link_poses(model, q, ["forearm_link"])["forearm_link"]
    p = np.array([0.04, 0.0, 0.2])
    force = np.column_stack([30 * np.cos(3 * t), 30 * np.sin(3 * t), np.full(k, 40.0)])
    moment = _lines(p, r, tr, force)
    loc = localize(model, q, force, moment, k // 2, LocalizeSettings(), sigma_f=1e-9)
    assert loc.localized and loc.link == "forearm_link"
    np.testing.assert_allclose(loc.p_link, p, atol=1e-9)
    np.testing.assert_allclose(loc.p_sensor, r[k // 2] @ p + tr[k // 2], atol=1e-9)


def test_localize_reports_unlocalized_for_one_direction() -> None:
    model = build_model(parse_urdf(bundled_urdf("ur5_ft.urdf")), "ft_sensor")
    k = 50
    q = np.tile([0.2, -1.3, 1.5, -1.4, -1.5, 0.3], (k, 1))
    r, tr = link_poses(model, q, ["forearm_link"])["forearm_link"]
    force = np.tile([10.0, 0.0, 40.0], (k, 1)) * np.sin(np.linspace(0.1, 3.0, k))[:, None]
    moment = _lines(np.array([0.04, 0.0, 0.2]), r, tr, force)
    loc = localize(model, q, force, moment, k // 2, LocalizeSettings())
    assert not loc.localized and loc.link is None
    assert np.isnan(loc.p_sensor).all()
    assert "the force's direction never turns beyond its noise" in loc.reason


@pytest.mark.parametrize("frac", [0.1, 0.5])
def test_min_fraction_selects_frames(frac: float) -> None:
    model = build_model(parse_urdf(bundled_urdf("ur5_ft.urdf")), "ft_sensor")
    k = 100
    q = np.tile([0.2, -1.3, 1.5, -1.4, -1.5, 0.3], (k, 1))
    force = np.column_stack([np.zeros(k), np.zeros(k), np.linspace(1, 100, k)])
    loc = localize(model, q, force, np.zeros((k, 3)), k - 1, LocalizeSettings(min_fraction=frac))
    assert loc.n_frames == int(np.sum(force[:, 2] >= frac * 100))


def test_forces_that_cancel_are_unlocalized_without_a_warning() -> None:
    """A contact whose force flips sign (mean direction nil) is flagged, never a numpy
    warning on stderr (every line a user sees starts with ``ftlog:``)."""
    import warnings

    model = build_model(parse_urdf(bundled_urdf("ur5_ft.urdf")), "ft_sensor")
    k = 40
    q = np.tile([0.2, -1.3, 1.5, -1.4, -1.5, 0.3], (k, 1))
    force = np.zeros((k, 3))
    force[:20, 2], force[20:, 2] = 30.0, -30.0
    moment = np.random.default_rng(0).normal(0.0, 0.01, (k, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loc = localize(model, q, force, moment, 5, LocalizeSettings())
    assert not loc.localized and loc.reason.startswith("uncertain")


def test_noisy_forces_leave_the_fit_unbiased_and_its_covariance_true() -> None:
    """Errors in variables: a light push (6 N, turning 11°, 0.3 m out) in 0.2 N of force
    noise and 0.005 N·m of moment noise, drawn 300 times in a moving frame. The plain
    least-squares point of noisy lines is pulled towards the sensor along the push (by
    about 6 cm here); the corrected fit's mean is within three of its standard errors of
    the point, and its covariance holds the draws as a χ² of three degrees of freedom
    says (95 % within d² = 7.81)."""
    from ftlog.contact.lines import fit_points_full

    rng = np.random.default_rng(7)
    k = 120
    rot = Rotation.from_rotvec(np.linspace(0, 0.2, k)[:, None] * [0.0, 0.6, 0.8]).as_matrix()
    trans = np.linspace([0.05, 0.0, 0.1], [0.08, 0.02, 0.12], k)
    p = np.array([0.02, -0.05, 0.3])
    turn = np.linspace(-0.1, 0.1, k)
    force = 6.0 * np.stack([np.sin(turn), 0.3 * np.cos(turn), -np.cos(turn)], 1)
    moment = _lines(p, rot, trans, force)
    got, d2, plain = [], [], []
    for _ in range(300):
        f = force + rng.normal(0, 0.2, force.shape)
        m = moment + rng.normal(0, 0.005, moment.shape)
        fit = fit_points_full(f, m, rot[None], trans[None], 0.2, 0.005)
        e = fit.p[0] - p
        got.append(e)
        d2.append(float(e @ np.linalg.solve(fit.cov[0], e)))
        a = -np.einsum("kij,kjl->kil", skew(f), rot).reshape(-1, 3)  # plain least squares
        b = (m - np.cross(trans, f)).reshape(-1)
        plain.append(np.linalg.lstsq(a, b, rcond=None)[0] - p)
    err = np.array(got)
    se = err.std(axis=0) / np.sqrt(len(err))
    assert np.all(np.abs(err.mean(axis=0)) < 3 * se + 1e-5)
    assert np.linalg.norm(np.mean(plain, axis=0)) > 0.03  # the bias the correction removes
    assert 0.90 <= float(np.mean(np.array(d2) <= 7.81)) <= 0.99


def _push(k: int, turn_deg: float, rng: np.random.Generator) -> np.ndarray:
    """A push of ``k`` frames rising from 1 N to 2 N and falling (the frames a localization
    uses: half the peak and more), its direction turning ``turn_deg``
    about a fixed axis, with 0.2 N of noise per axis: forces (k, 3)."""
    s = np.linspace(0.0, 1.0, k)
    mag = 1.0 + 1.0 * np.sin(np.pi * s)
    ang = np.radians(turn_deg) * s
    f = mag[:, None] * np.stack((np.cos(ang), np.sin(ang), np.zeros(k)), axis=1)
    return f + rng.normal(0.0, 0.2, f.shape)


def test_a_light_push_that_turns_under_its_noise_a_frame_turns_over_its_frames() -> None:
    """A 2 N push turning 40° over 280 frames: its directions spread 1.36–1.49 times what
    the noise alone gives (0.2 N a frame on 1–2 N, each frame about as uncertain as the
    turn), under the 1.5 a few frames would need; the frames together show it."""
    rng = np.random.default_rng(1)
    r = np.broadcast_to(np.eye(3), (280, 3, 3))
    assert all(_turns(r, _push(280, 40.0, rng), 0.2) for _ in range(20))


@pytest.mark.parametrize("k", [15, 80, 600])
def test_a_push_that_never_turns_does_not_turn_by_its_noise(k: int) -> None:
    """The same push without a turn, short or long: its noise alone never reads as one."""
    rng = np.random.default_rng(2)
    r = np.broadcast_to(np.eye(3), (k, 3, 3))
    assert not any(_turns(r, _push(k, 0.0, rng), 0.2) for _ in range(200))


def test_events_localized_in_processes_as_in_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """The events' localization split over forked processes gives what one process gives,
    bit for bit (the same functions on the same arrays; each part's contacts fitted
    together, in other company than in one process)."""
    from pathlib import Path

    import ftlog.engine.localize as localize
    import ftlog.engine.stages as stages
    from ftlog import parallel
    from ftlog.engine.stages import analyze

    parts: list[int] = []

    def forking(fn, args):  # type: ignore[no-untyped-def]
        parts.append(len(args))
        return parallel.map_forked(fn, args)

    session = Path(__file__).parents[2] / "fixtures" / "moving_6dof.mcap"
    monkeypatch.setenv("FTLOG_THREADS", "2")
    monkeypatch.setattr(stages, "FORK_EVENTS_WHOLE", 8)
    monkeypatch.setattr(localize, "map_forked", forking)
    forked = analyze(session)
    assert (
        len(forked.localization.events) >= 8 and parallel._TASK is None and parts and parts[0] == 2
    )
    monkeypatch.setenv("FTLOG_THREADS", "1")
    alone = analyze(session)
    assert [r.event for r in forked.localization.events] == [
        r.event for r in alone.localization.events
    ]
    for f, a in zip(forked.localization.events, alone.localization.events, strict=True):
        assert f.loc.link == a.loc.link and f.loc.reason == a.loc.reason
        np.testing.assert_array_equal(f.loc.p_sensor, a.loc.p_sensor)
        assert f.loc.r95_m == a.loc.r95_m


def test_even_parts() -> None:
    from ftlog.parallel import even_parts

    assert even_parts([], 2) == []
    assert even_parts([5], 2) == [[0]]
    assert even_parts([1, 1, 1, 1], 2) == [[0, 1], [2, 3]]
    assert even_parts([10, 1, 1, 1, 1], 2) == [[0], [1, 2, 3, 4]]
    parts = even_parts(list(range(1, 40)), 3)
    assert [i for p in parts for i in p] == list(range(39)) and len(parts) == 3
