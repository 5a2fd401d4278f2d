"""RigidMotion: keyframes hit, exact rates, continuity, holding still, closed forms, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from potentia.motion import RigidMotion

H = 1e-6  # time step of the central differences (s): truncation ~H² · |R'''|, rounding ~1e-16 / H


def _vee(W):
    """w of the skew part of W: W ≈ [w]×."""
    return 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])


def _random_motion(seed=0, K=7):
    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.uniform(0.2, 1.0, K)) - 0.5
    translations = rng.normal(scale=0.5, size=(K, 3))
    rotations = rng.normal(scale=1.5, size=(K, 3))  # angles up to about 4 rad: keys beyond π too
    return RigidMotion(times, translations, rotations, center=rng.normal(size=3))


def _samples(motion, count=300, seed=1):
    """Times inside and outside the keyed range, none within 5 H of a key (R is C¹ there, not C²)."""
    ts = motion.times
    t = np.random.default_rng(seed).uniform(ts[0] - 0.5, ts[-1] + 0.5, count)
    return t[np.min(np.abs(t[:, None] - ts[None]), axis=1) > 5 * H]


def test_keyframes_are_hit_exactly():
    m = _random_motion()
    for k, t in enumerate(m.times):
        R, T, _, _ = m.at(t)
        assert np.array_equal(T, m.translations[k])
        assert np.abs(R - Rotation.from_rotvec(np.array(m.rotations[k])).as_matrix()).max() < 1e-14
        # and from the left, the interval before ends on the same pose
        R_left, T_left, _, _ = m.at(t - 1e-12)
        assert np.abs(R_left - R).max() < 1e-10 and np.abs(T_left - T).max() < 1e-10


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rates_are_the_exact_time_derivatives(seed):
    m = _random_motion(seed)
    t = _samples(m, seed=seed + 10)
    poses = [m.at(ti) for ti in t]
    scale_w = max(np.linalg.norm(p[2]) for p in poses)
    scale_v = max(np.linalg.norm(p[3]) for p in poses)
    for ti, (R, _, omega, V) in zip(t, poses, strict=True):
        Rp, Tp, _, _ = m.at(ti + H)
        Rm, Tm, _, _ = m.at(ti - H)
        W = (Rp - Rm) / (2 * H) @ R.T  # (dR/dt) Rᵀ = [ω]×: skew
        assert np.abs(W + W.T).max() <= 1e-7 * scale_w
        assert np.abs(_vee(W) - omega).max() <= 1e-7 * scale_w
        assert np.abs((Tp - Tm) / (2 * H) - V).max() <= 1e-7 * scale_v


def test_rates_are_continuous_across_keyframes():
    m = _random_motion(3)
    eps = 1e-12  # the one-sided rates differ by about 2 eps |dω/dt| (~200 rad/s² here) plus rounding
    rates = [m.at(t)[2:] for t in m.times]
    scale = max(max(np.linalg.norm(w), np.linalg.norm(v)) for w, v in rates)
    for t in m.times:
        (_, _, w_left, v_left), (_, _, w_right, v_right) = m.at(t - eps), m.at(t + eps)
        assert np.abs(w_left - w_right).max() <= 1e-9 * scale
        assert np.abs(v_left - v_right).max() <= 1e-9 * scale
    for t in (m.times[0] + eps, m.times[-1] - eps):  # clamped: starts and stops at rest
        _, _, omega, V = m.at(t)
        assert np.abs(omega).max() <= 1e-9 * scale and np.abs(V).max() <= 1e-9 * scale


def test_translation_acceleration_is_continuous_at_interior_keys():
    """The clamped cubic spline is C²: one-sided differences of V agree at every interior key."""
    m = _random_motion(4)
    d = 1e-5
    for t in m.times[1:-1]:
        left = (m.at(t - d)[3] - m.at(t - 2 * d)[3]) / d
        right = (m.at(t + 2 * d)[3] - m.at(t + d)[3]) / d
        assert np.abs(left - right).max() <= 1e-3 * np.abs(left).max()  # O(3 d |T'''|) differencing error


def test_holds_still_outside_the_keyed_range():
    m = _random_motion(5)
    p0 = np.random.default_rng(0).normal(size=(5, 3))
    for t, k in ((m.times[0] - 3.0, 0), (m.times[0], 0), (m.times[-1], -1), (m.times[-1] + 7.0, -1)):
        R, T, omega, V = m.at(t)
        assert np.array_equal(T, m.translations[k])
        assert np.abs(R - Rotation.from_rotvec(np.array(m.rotations[k])).as_matrix()).max() < 1e-14
        assert not omega.any() and not V.any()
        assert not m.apply(p0, t)[1].any()


def test_one_key_is_a_constant_pose():
    m = RigidMotion([2.0], [[1.0, 2.0, 3.0]], [[0.0, 0.0, np.pi / 2]], center=[1.0, 0.0, 0.0])
    for t in (-1.0, 2.0, 5.0):
        p, v = m.apply([[2.0, 0.0, 0.0]], t)
        assert np.allclose(p, [[2.0, 3.0, 3.0]], atol=1e-15, rtol=0) and not v.any()


def test_two_translation_keys_are_a_smoothstep():
    """Clamped at both ends, one interval: T = ΔT (3s² − 2s³), peak speed 1.5 ΔT / h at s = 1/2."""
    m = RigidMotion([1.0, 3.0], [[0.0, 0.0, 0.0], [0.4, -0.2, 0.0]])
    for s in np.linspace(0.0, 1.0, 11):
        _, T, _, V = m.at(1.0 + 2.0 * s)
        assert np.allclose(T, (3 * s**2 - 2 * s**3) * np.array([0.4, -0.2, 0.0]), atol=1e-15)
        assert np.allclose(V, 6 * s * (1 - s) / 2.0 * np.array([0.4, -0.2, 0.0]), atol=1e-15)


def test_keys_on_a_line_move_at_constant_speed_away_from_the_ends():
    """The clamped end slopes' effect decays by 2 − √3 per key, so mid-range V is the line's speed."""
    times = np.linspace(0.0, 3.0, 31)
    u = np.array([0.0, 0.0, 0.2])
    m = RigidMotion(times, times[:, None] * u)
    for t in np.linspace(0.8, 2.2, 57):  # at least 8 keys from either end: (2 − √3)^8 ≈ 3e-5
        _, T, _, V = m.at(t)
        assert np.abs(V - u).max() <= 1e-4 * 0.2 and np.abs(T - t * u).max() <= 1e-5 * 0.2


def test_a_constant_rate_rotation_is_reproduced():
    """Keys exp(t_k w) of a constant rate w about a fixed axis, unevenly spaced, angles to 5 rad.

    Between interior keys the three control vectors a_k are all parallel to w and
    equal, and the cumulative basis sums to 3s, so R(t) = exp(t w) and ω = w exactly:
    the only error is rounding, far below the 1e-12 asked. On the two end intervals
    the clamped start and stop replace t by a ramp whose closed form is known:
    θ = t_0 + h (2s² − s³) on the first, t_{K−2} + h (s + s² − s³) on the last.
    """
    w = 2.0 * np.array([1.0, -2.0, 2.0]) / 3.0  # 2 rad/s
    times = np.array([0.0, 0.3, 0.5, 0.9, 1.4, 1.7, 2.1, 2.5])  # at most 1 rad apart
    m = RigidMotion(times, rotations=times[:, None] * w, center=[0.3, 0.1, -0.2])
    h0, h1 = times[1] - times[0], times[-1] - times[-2]
    for t in np.linspace(times[0] - 0.2, times[-1] + 0.2, 401):
        if t <= times[0]:
            angle, rate = times[0], 0.0
        elif t < times[1]:
            s = (t - times[0]) / h0
            angle, rate = times[0] + h0 * (2 * s**2 - s**3), 4 * s - 3 * s**2
        elif t < times[-2]:
            angle, rate = t, 1.0
        elif t < times[-1]:
            s = (t - times[-2]) / h1
            angle, rate = times[-2] + h1 * (s + s**2 - s**3), 1 + 2 * s - 3 * s**2
        else:
            angle, rate = times[-1], 0.0
        R, T, omega, _ = m.at(t)
        assert np.abs(R - Rotation.from_rotvec(angle * w).as_matrix()).max() < 1e-12, t
        assert np.abs(omega - rate * w).max() < 1e-12, t
        assert not T.any()
    # the ramps stay within 4/27 h |w| of the constant rate: the largest of h s (1 − s)²
    s = np.linspace(0.0, 1.0, 1001)
    assert np.max(np.abs(2 * s**2 - s**3 - s)) == pytest.approx(4 / 27, rel=1e-4)


def test_equivalent_rotation_vectors_give_the_same_motion():
    """Keys past π, given as θ or as θ − 2π about the same axis: the short way either way."""
    axis = np.array([0.0, 0.6, 0.8])
    angles = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    wrapped = np.where(angles > np.pi, angles - 2 * np.pi, angles)
    times = np.arange(7.0)
    a = RigidMotion(times, rotations=angles[:, None] * axis)
    b = RigidMotion(times, rotations=wrapped[:, None] * axis)
    for t in np.linspace(-0.5, 6.5, 141):
        Ra, _, wa, _ = a.at(t)
        Rb, _, wb, _ = b.at(t)
        assert np.abs(Ra - Rb).max() < 1e-12 and np.abs(wa - wb).max() < 1e-12


def test_apply_velocities_are_differences_of_positions():
    m = _random_motion(6)
    p0 = np.random.default_rng(2).normal(size=(9, 3))
    for t in _samples(m, count=60, seed=7):
        x, v = m.apply(p0, t)
        R, T, _, _ = m.at(t)
        assert np.allclose(x, m.center + T + (p0 - m.center) @ R.T, rtol=0, atol=1e-14)
        fd = (m.apply(p0, t + H)[0] - m.apply(p0, t - H)[0]) / (2 * H)
        assert np.abs(fd - v).max() <= 1e-7 * max(1.0, np.abs(v).max())


def test_to_body_inverts_apply():
    m = _random_motion(7)
    p0 = np.random.default_rng(3).normal(size=(12, 3))
    for t in np.linspace(m.times[0] - 1.0, m.times[-1] + 1.0, 37):
        x, _ = m.apply(p0, t)
        assert np.abs(m.to_body(x, t) - p0).max() < 1e-13
        assert np.abs(m.apply(m.to_body(p0, t), t)[0] - p0).max() < 1e-13


def test_the_identity_is_static_and_moves_nothing():
    p0 = np.random.default_rng(4).normal(size=(6, 3))
    for m in (RigidMotion([0.0, 1.0, 2.0]), RigidMotion([0.0, 1.0], np.zeros((2, 3)), np.zeros((2, 3)), [1, 2, 3])):
        assert m.is_static
        for t in (-1.0, 0.5, 1.5, 3.0):
            x, v = m.apply(p0, t)
            assert np.array_equal(x, p0) and not v.any()
            assert np.array_equal(m.to_body(p0, t), p0)
    assert not RigidMotion([0.0, 1.0], [[0, 0, 0], [0, 0, 1e-9]]).is_static
    assert not RigidMotion([0.0], rotations=[[1e-9, 0, 0]]).is_static


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (
            {"times": [0.0, 0.5, 0.5]},
            r"RigidMotion: times must be strictly increasing, got times\[2\] = 0.5 after times\[1\] = 0.5",
        ),
        ({"times": [1.0, 0.0]}, r"times\[1\] = 0 after times\[0\] = 1"),
        ({"times": [0.0, np.nan]}, r"RigidMotion: times\[1\] = nan is not finite"),
        ({"times": []}, "RigidMotion: times must hold at least one keyframe"),
        ({"times": [[0.0, 1.0]]}, r"RigidMotion: times must have shape \(K,\)"),
        ({"times": "abc"}, "RigidMotion: times must be an array of numbers"),
        (
            {"translations": np.zeros((2, 3))},
            r"RigidMotion: translations must have shape \(3, 3\) like times, got \(2, 3\)",
        ),
        ({"rotations": np.zeros((3, 4))}, r"RigidMotion: rotations must have shape \(3, 3\) like times, got \(3, 4\)"),
        (
            {"rotations": [[0, 0, 0], [0, np.inf, 0], [0, 0, 0]]},
            r"RigidMotion: rotations\[\[1, 1\]\] = inf is not finite",
        ),
        ({"translations": [[0, 0, 0], [0, 0, 0], [np.nan, 0, 0]]}, r"RigidMotion: translations\[\[2, 0\]\] = nan"),
        ({"center": [0.0, 1.0]}, r"RigidMotion: center must have shape \(3,\), got \(2,\)"),
        ({"center": [0.0, 1.0, np.inf]}, r"RigidMotion: center\[2\] = inf is not finite"),
    ],
)
def test_bad_input_is_refused(kwargs, message):
    args = {"times": [0.0, 1.0, 2.0]} | kwargs
    with pytest.raises(ValueError, match=message):
        RigidMotion(**args)


def test_bad_evaluation_arguments_are_refused():
    m = RigidMotion([0.0, 1.0])
    with pytest.raises(ValueError, match="RigidMotion.at: t = nan is not finite"):
        m.at(np.nan)
    with pytest.raises(ValueError, match=r"RigidMotion.apply: points must have shape \(n, 3\), got \(3,\)"):
        m.apply([0.0, 0.0, 0.0], 0.5)
    with pytest.raises(ValueError, match=r"RigidMotion.to_body: x must have shape \(n, 3\), got \(2, 2\)"):
        m.to_body(np.zeros((2, 2)), 0.5)
