import math

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st

from hexotica.control.kinematics import (
    LegGeometry,
    LegKinematics,
    damping,
    forward,
    inverse,
    jacobian,
    joint_velocities,
)

geometries = st.builds(
    LegGeometry,
    length_1=st.floats(0.02, 0.2),
    length_2=st.floats(0.02, 0.2),
    coxa=st.sampled_from([0.0, 0.0]) | st.floats(0.0, 0.05),
)
# Knee-up postures away from the folded/stretched singularities, as inverse() returns them.
postures = st.tuples(
    st.floats(-math.pi + 0.01, math.pi - 0.01),
    st.floats(-1.5, 1.5),
    st.floats(-math.pi + 0.05, -0.05),
)


@given(geometries, postures)
def test_fk_after_ik_returns_the_point(geom: LegGeometry, q: tuple[float, float, float]) -> None:
    p = forward(geom, q)
    # The foot must be off the hip axis for the coxa angle to mean anything.
    assume(math.hypot(p[0], p[1]) > 1e-3)
    res = inverse(geom, p)
    assert res.reachable, res.reason
    np.testing.assert_allclose(forward(geom, res.q), p, atol=1e-9)


@given(geometries, postures)
# A folded knee with the tibia longer than the femur: the femur came out as -1 + 2 pi.
@example(LegGeometry(length_1=0.02, length_2=0.05, coxa=0.03125), (0.0, -1.0, -3.0625))
def test_ik_recovers_the_knee_up_posture(geom: LegGeometry, q: tuple[float, float, float]) -> None:
    p = forward(geom, q)
    r = geom.coxa + geom.length_1 * math.cos(q[1]) + geom.length_2 * math.cos(q[1] + q[2])
    assume(r > 1e-3)  # a foot behind the hip axis is reached with the coxa turned half a turn
    res = inverse(geom, p)
    np.testing.assert_allclose(res.q, q, atol=1e-6)


@given(geometries, st.floats(-math.pi, math.pi), st.floats(1.001, 3.0), st.floats(-1.5, 1.5))
def test_points_beyond_reach_are_reported_not_raised(
    geom: LegGeometry, heading: float, factor: float, elevation: float
) -> None:
    reach = (geom.length_1 + geom.length_2) * factor
    r = geom.coxa + reach * math.cos(elevation)
    p = (r * math.cos(heading), r * math.sin(heading), reach * math.sin(elevation))
    res = inverse(geom, p)
    assert not res.reachable
    assert res.reason.startswith("too far")


def test_points_inside_the_folded_leg_are_too_close() -> None:
    geom = LegGeometry(0.07, 0.10)
    res = inverse(geom, (0.01, 0.0, -0.01))
    assert not res.reachable
    assert "too close" in res.reason


def test_joint_limits_make_a_point_unreachable_and_name_the_joint() -> None:
    geom = LegGeometry(0.07, 0.10)
    p = forward(geom, (0.5, 0.2, -1.4))
    assert inverse(geom, p).reachable
    res = inverse(geom, p, limits=[(-0.3, 0.3), (-1, 1), (-3, 0)])
    assert not res.reachable
    assert "coxa" in res.reason


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_target_that_is_not_finite_is_unreachable(bad: float, axis: int) -> None:
    geom = LegGeometry(0.07, 0.10, coxa=0.02)
    p = [0.10, 0.0, -0.08]
    p[axis] = bad
    for limits in (None, [(-3, 3), (-3, 3), (-3, 3)]):
        res = inverse(geom, p, limits)
        assert not res.reachable
        assert "not a finite point" in res.reason
        assert np.isnan(res.q).all()


@given(geometries, postures)
def test_jacobian_matches_finite_differences(
    geom: LegGeometry, q: tuple[float, float, float]
) -> None:
    qa = np.array(q)
    h = 1e-6
    numeric = np.stack(
        [(forward(geom, qa + h * e) - forward(geom, qa - h * e)) / (2 * h) for e in np.eye(3)],
        axis=1,
    )
    np.testing.assert_allclose(jacobian(geom, qa), numeric, atol=1e-7)


@given(geometries, postures)
def test_jacobian_determinant_is_r_l1_l2_sin_q2(
    geom: LegGeometry, q: tuple[float, float, float]
) -> None:
    r = math.hypot(*forward(geom, q)[:2])
    expected = r * geom.length_1 * geom.length_2 * abs(math.sin(q[2]))
    assert abs(np.linalg.det(jacobian(geom, q))) == pytest.approx(expected, rel=1e-6, abs=1e-12)


def test_vectorised_over_leading_axes() -> None:
    geom = LegGeometry(0.07, 0.10, 0.02)
    qs = np.random.default_rng(1).uniform(-1, 1, size=(4, 5, 3))
    assert forward(geom, qs).shape == (4, 5, 3)
    assert jacobian(geom, qs).shape == (4, 5, 3, 3)
    np.testing.assert_allclose(forward(geom, qs)[2, 3], forward(geom, qs[2, 3]))


@given(geometries, postures, st.tuples(*[st.floats(-0.2, 0.2)] * 3))
def test_joint_velocities_move_the_foot_at_v_away_from_singularities(
    geom: LegGeometry, q: tuple[float, float, float], v: tuple[float, float, float]
) -> None:
    jac = jacobian(geom, q)
    assume(abs(np.linalg.det(jac)) > 1e-4)
    qd = joint_velocities(geom, q, v)
    np.testing.assert_allclose(jac @ qd, v, atol=1e-9)


@given(geometries, st.floats(-1, 1), st.floats(-1.5, 1.5), st.floats(-1e-4, 1e-4))
def test_damped_solution_stays_bounded_at_the_stretched_singularity(
    geom: LegGeometry, q0: float, q1: float, q2: float
) -> None:
    # Straight leg: J is singular; a velocity along the leg cannot be produced and must not
    # blow up the joint speeds. Damped least squares bounds |qdot| by |v| / (2 lambda).
    q = (q0, q1, q2)
    v = forward(geom, (q0, q1, 0.0)) / (geom.length_1 + geom.length_2) * 0.1
    lam2 = damping(abs(float(np.linalg.det(jacobian(geom, q)))))
    assert lam2 > 0
    qd = joint_velocities(geom, q, v)
    assert np.all(np.isfinite(qd))
    assert np.linalg.norm(qd) <= np.linalg.norm(v) / (2 * math.sqrt(lam2)) + 1e-9


def test_damping_is_zero_above_threshold_and_grows_below() -> None:
    assert damping(1.0) == 0.0
    assert damping(0.0) > damping(2e-5) > damping(4e-5) > 0.0


@given(geometries, postures, st.tuples(*[st.floats(-0.2, 0.2)] * 3))
def test_plain_float_hot_path_agrees_with_the_numpy_reference(
    geom: LegGeometry, q: tuple[float, float, float], v: tuple[float, float, float]
) -> None:
    fast = LegKinematics(geom)
    np.testing.assert_allclose(fast.forward(*q), forward(geom, q), atol=1e-12)
    np.testing.assert_allclose(
        fast.joint_velocities(*q, v), joint_velocities(geom, q, v), rtol=1e-6, atol=1e-9
    )


def test_plain_float_hot_path_agrees_when_damped() -> None:
    geom = LegGeometry(0.07, 0.10, 0.01)
    fast = LegKinematics(geom)
    for q in [(0.2, 0.3, -1e-4), (0.0, 0.4, -0.01), (1.0, -0.2, 3e-3)]:
        v = (0.05, -0.02, 0.03)
        assert damping(abs(np.linalg.det(jacobian(geom, q)))) > 0
        np.testing.assert_allclose(
            fast.joint_velocities(*q, v), joint_velocities(geom, q, v), rtol=1e-6, atol=1e-9
        )
