r"""Kinematics of one three-joint leg: forward, inverse (closed form), Jacobian, joint velocities.

Theory of operation
-------------------
The leg is the seed's ``leg_struct`` chain: a vertical hip axis (the coxa joint), then two pitch
joints, femur and tibia, with member lengths ``length_1`` and ``length_2``. An optional horizontal
``coxa`` offset between the hip axis and the femur axis generalises it (0 reproduces the seed).

Every leg works in its own frame, fixed to the body at the hip (origin on the coxa axis)::

      top view, z out of the page               side view, in the leg's vertical plane

            y (forward)                          z (up)
            ^                                    ^        knee
            |      * foot                        |         o
            |     /                              |   l1   / \   q2 < 0: the tibia folds
            |    /  r                            |  q1 > 0/   \  down from the femur line
            |   /                                |    /        \ l2
            |  / q0 > 0, counter-clockwise       o--o           \
            | /                                  hip coxa        \
      ------o---------------> x (outward,        ------------------*------> r (outward)
           hip                 away from body)                    foot (z < 0 standing)

- ``q0`` (coxa) turns about +z, counter-clockwise seen from above; 0 points the leg along +x.
- ``q1`` (femur) is the femur's elevation above the horizontal; positive lifts the knee.
- ``q2`` (tibia) is measured from the femur's line; negative folds the tibia downward, which is
  the "knee up" posture that every solution of :func:`inverse` returns.

A left leg uses the mirror image of this frame (x outward, y forward, z up: left-handed in body
terms); the arithmetic is the same and only the direction of travel changes sign (see
:mod:`hexotica.control.leg`).

Forward kinematics::

    r = coxa + l1 cos q1 + l2 cos(q1 + q2)
    p = (r cos q0, r sin q0, l1 sin q1 + l2 sin(q1 + q2))

Singularities: the planar part of the Jacobian has determinant ``l1 l2 sin q2``, so the leg is
singular when stretched out or folded flat (``sin q2 = 0``); the coxa column vanishes when the
foot is on the hip axis (``r = 0``). :func:`joint_velocities` therefore uses damped least squares
(Nakamura & Hanafusa 1986; Wampler 1986) with a damping that is zero away from singularities and
grows smoothly as the manipulability ``w = |det J|`` falls below a threshold ``w0``::

    lambda^2 = 0                                 if w >= w0
             = lambda_max^2 (1 - (w / w0)^2)     otherwise
    qdot     = J^T (J J^T + lambda^2 I)^-1  v

The numpy functions here are the reference, vectorised over leading axes. The hot path (100 Hz per
leg) uses :class:`LegKinematics`, the same formulas in plain floats, because numpy's per-call
overhead dominates on 3-element arrays (``hexotica bench kinematics`` measures both); the tests
check that the two agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
Vec3 = tuple[float, float, float]

#: manipulability (|det J|, in m^3) below which damping starts; see the module docstring
DEFAULT_W0 = 5e-5
#: damping at the singularity itself (m)
DEFAULT_LAMBDA_MAX = 0.02


@dataclass(frozen=True, slots=True)
class LegGeometry:
    """Member lengths in metres: ``coxa`` (hip axis to femur axis), ``length_1`` (femur),
    ``length_2`` (tibia), names as in the seed's ``leg_struct``."""

    length_1: float
    length_2: float
    coxa: float = 0.0

    def __post_init__(self) -> None:
        if not (self.length_1 > 0 and self.length_2 > 0 and self.coxa >= 0):
            raise ValueError(f"leg lengths must be positive and coxa >= 0, got {self}")


@dataclass(frozen=True, slots=True)
class IKResult:
    """What :func:`inverse` found: joint angles ``q`` (3,), whether the point is ``reachable``,
    and if not, ``reason`` in words. When unreachable, ``q`` is the nearest posture the solver
    could form (the leg pointed at the target, stretched or folded), useful as a hint only."""

    q: FloatArray
    reachable: bool
    reason: str = ""


def forward(geom: LegGeometry, q: npt.ArrayLike) -> FloatArray:
    """Foot position ``(..., 3)`` in the leg frame for joint angles ``q`` of shape ``(..., 3)``."""
    qa = np.asarray(q, dtype=np.float64)
    q0, q1, q2 = qa[..., 0], qa[..., 1], qa[..., 2]
    q12 = q1 + q2
    r = geom.coxa + geom.length_1 * np.cos(q1) + geom.length_2 * np.cos(q12)
    z = geom.length_1 * np.sin(q1) + geom.length_2 * np.sin(q12)
    return np.stack([r * np.cos(q0), r * np.sin(q0), z], axis=-1)


def inverse(
    geom: LegGeometry,
    p: npt.ArrayLike,
    limits: npt.ArrayLike | None = None,
) -> IKResult:
    """Closed-form inverse kinematics of one foot position ``p`` (3,), knee-up solution.

    ``limits``, if given, is ``(3, 2)``: ``[lo, hi]`` per joint in radians; a solution outside
    them is reported unreachable with the joint named. Never raises on a finite point; a
    target with a NaN or infinite coordinate is unreachable (``q`` all NaN).
    """
    x, y, z = (float(v) for v in np.asarray(p, dtype=np.float64).reshape(3))
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        # NaN compares false with every bound below, so it would pass them all.
        return IKResult(q=np.full(3, math.nan), reachable=False,
                        reason=f"target ({x}, {y}, {z}) is not a finite point")
    horizontal = math.hypot(x, y)
    # On the hip axis the coxa angle is free; 0 is as good as any and keeps FK(IK(p)) = p.
    q0 = math.atan2(y, x) if horizontal > 1e-12 else 0.0
    q1, q2, reason = _planar(geom, horizontal - geom.coxa, z)
    if reason and geom.coxa > 0.0 and horizontal > 1e-12:
        # With a coxa offset, a foot close to the hip may be reachable only with the leg
        # turned half a turn, reaching back past the hip axis.
        q1b, q2b, reason_b = _planar(geom, -horizontal - geom.coxa, z)
        if not reason_b:
            q0 = math.atan2(-y, -x)
            q1, q2, reason = q1b, q2b, ""
    q = np.array([q0, q1, q2])
    if not reason and limits is not None:
        lim = np.asarray(limits, dtype=np.float64).reshape(3, 2)
        for j, name in enumerate(("coxa", "femur", "tibia")):
            if not lim[j, 0] <= q[j] <= lim[j, 1]:
                reason = (
                    f"{name} angle {q[j]:.4f} rad outside its range "
                    f"[{lim[j, 0]:.4f}, {lim[j, 1]:.4f}]"
                )
                break
    return IKResult(q=q, reachable=not reason, reason=reason)


def _planar(geom: LegGeometry, r: float, z: float) -> tuple[float, float, str]:
    """The two-link arm in the leg's plane: (q1, q2, why unreachable or "")."""
    l1, l2 = geom.length_1, geom.length_2
    d = math.hypot(r, z)
    c2 = (d * d - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    reason = ""
    # A hair of tolerance so that points exactly at full stretch (c2 = 1) count as reachable.
    if c2 > 1.0 + 1e-12:
        reason = f"too far: {d:.4f} m from the femur axis, the leg reaches {l1 + l2:.4f} m"
    elif c2 < -1.0 - 1e-12:
        reason = f"too close: {d:.4f} m from the femur axis, the leg folds to {abs(l1 - l2):.4f} m"
    q2 = -math.acos(min(1.0, max(-1.0, c2)))
    q1 = math.atan2(z, r) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    # The difference of two atan2s spans (-2 pi, 2 pi): bring it back to [-pi, pi], the range a
    # joint-limit check and the knee-up posture are stated in.
    return math.remainder(q1, math.tau), q2, reason


def jacobian(geom: LegGeometry, q: npt.ArrayLike) -> FloatArray:
    """``d p / d q``, shape ``(..., 3, 3)``: row i is foot coordinate i, column j is joint j."""
    qa = np.asarray(q, dtype=np.float64)
    q0, q1, q2 = qa[..., 0], qa[..., 1], qa[..., 2]
    q12 = q1 + q2
    s0, c0 = np.sin(q0), np.cos(q0)
    a = geom.length_1 * np.cos(q1)
    b = geom.length_2 * np.cos(q12)
    sa = geom.length_1 * np.sin(q1)
    sb = geom.length_2 * np.sin(q12)
    r = geom.coxa + a + b
    dr1, dr2 = -(sa + sb), -sb  # dr/dq1, dr/dq2
    dz1, dz2 = a + b, b  # dz/dq1, dz/dq2
    zero = np.zeros_like(r)
    rows = [
        np.stack([-r * s0, c0 * dr1, c0 * dr2], axis=-1),
        np.stack([r * c0, s0 * dr1, s0 * dr2], axis=-1),
        np.stack([zero, dz1, dz2], axis=-1),
    ]
    return np.stack(rows, axis=-2)


def damping(w: float, w0: float = DEFAULT_W0, lambda_max: float = DEFAULT_LAMBDA_MAX) -> float:
    """The damped-least-squares ``lambda^2`` for manipulability ``w`` (module docstring)."""
    if w >= w0:
        return 0.0
    return lambda_max * lambda_max * (1.0 - (w / w0) ** 2)


def joint_velocities(
    geom: LegGeometry,
    q: npt.ArrayLike,
    v: npt.ArrayLike,
    w0: float = DEFAULT_W0,
    lambda_max: float = DEFAULT_LAMBDA_MAX,
) -> FloatArray:
    """Joint velocities ``(3,)`` (rad/s) that move the foot at ``v`` (3,) (m/s) from posture ``q``.

    Exactly ``J^-1 v`` away from singularities; damped least squares near them, so the result
    stays bounded (and tracks ``v`` only approximately) where ``J`` is not invertible.
    """
    jac = jacobian(geom, q)
    va = np.asarray(v, dtype=np.float64)
    lam2 = damping(abs(float(np.linalg.det(jac))), w0, lambda_max)
    if lam2 == 0.0:
        return np.asarray(np.linalg.solve(jac, va), dtype=np.float64)
    return np.asarray(jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(3), va), dtype=np.float64)


@dataclass(frozen=True, slots=True)
class LegKinematics:
    """The same formulas as the numpy functions, in plain floats, for the per-tick hot path."""

    geom: LegGeometry
    w0: float = DEFAULT_W0
    lambda_max: float = DEFAULT_LAMBDA_MAX

    def forward(self, q0: float, q1: float, q2: float) -> Vec3:
        """Foot position for joint angles (see :func:`forward`)."""
        g = self.geom
        r = g.coxa + g.length_1 * math.cos(q1) + g.length_2 * math.cos(q1 + q2)
        z = g.length_1 * math.sin(q1) + g.length_2 * math.sin(q1 + q2)
        return (r * math.cos(q0), r * math.sin(q0), z)

    def joint_velocities(self, q0: float, q1: float, q2: float, v: Vec3) -> Vec3:
        """Joint velocities for foot velocity ``v`` (see :func:`joint_velocities`).

        The Jacobian is block-structured (coxa about z, then a planar two-link arm), so
        ``J^-1 v`` splits into a 1-D and a 2x2 solve; near a singularity the full 3x3
        damped solve is done by Cramer's rule.
        """
        g = self.geom
        s0, c0 = math.sin(q0), math.cos(q0)
        a, b = g.length_1 * math.cos(q1), g.length_2 * math.cos(q1 + q2)
        sa, sb = g.length_1 * math.sin(q1), g.length_2 * math.sin(q1 + q2)
        r = g.coxa + a + b
        dr1, dr2, dz1, dz2 = -(sa + sb), -sb, a + b, b
        det2 = dr1 * dz2 - dr2 * dz1
        lam2 = damping(abs(r * det2), self.w0, self.lambda_max)
        vx, vy, vz = v
        if lam2 == 0.0:
            # Rotate v into the leg's plane: radial, tangential, vertical.
            vr = c0 * vx + s0 * vy
            vt = -s0 * vx + c0 * vy
            return (vt / r, (vr * dz2 - dr2 * vz) / det2, (dr1 * vz - dz1 * vr) / det2)
        jac = (
            (-r * s0, c0 * dr1, c0 * dr2),
            (r * c0, s0 * dr1, s0 * dr2),
            (0.0, dz1, dz2),
        )
        # m = J J^T + lam2 I (symmetric); solve m u = v, then qdot = J^T u.
        m = [[sum(jac[i][k] * jac[j][k] for k in range(3)) for j in range(3)] for i in range(3)]
        for i in range(3):
            m[i][i] += lam2
        u = _solve3(m, (vx, vy, vz))
        return (
            jac[0][0] * u[0] + jac[1][0] * u[1],
            jac[0][1] * u[0] + jac[1][1] * u[1] + jac[2][1] * u[2],
            jac[0][2] * u[0] + jac[1][2] * u[1] + jac[2][2] * u[2],
        )


def _solve3(m: list[list[float]], v: Vec3) -> Vec3:
    """Cramer's rule for a 3x3 system (m is positive definite here, so det > 0)."""

    def det(a: list[list[float]]) -> float:
        return (
            a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
        )

    d = det(m)
    out = []
    for col in range(3):
        a = [row[:] for row in m]
        for i in range(3):
            a[i][col] = v[i]
        out.append(det(a) / d)
    return (out[0], out[1], out[2])
