"""UR5e kinematics from Universal Robots' published DH parameters.

- ``fk(q (6,)) -> (4, 4)``: base -> flange ("ee", DH frame 6; +Z out of the flange).
- ``ik_all(T (4, 4)) -> (k, 6)``: the closed-form solutions (up to 8), no limits applied.
- ``ik_nearest(T, q_now) -> (6,) | None``: the in-limits solution nearest ``q_now``.

The closed form follows the classic derivation for the UR family (spherical-offset wrist,
parallel shoulder/elbow/wrist-1 axes). It is exact and deterministic, unlike an iterative solver.
"""

from __future__ import annotations

import math

import numpy as np

# Universal Robots UR5e DH table (TASK_FACTS.md).
D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])
MASSES = np.array([3.761, 8.058, 2.846, 1.37, 1.3, 0.365])
LIMITS = np.array([2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi])
MAX_VELOCITY = np.pi  # rad/s, every joint
TORQUES = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])


# Plain-float copies of the table: IK and FK run a few dozen tiny transforms per policy step,
# where numpy's per-call overhead on scalars (not the arithmetic) is the cost.
_A, _D = A.tolist(), D.tolist()
_CA, _SA = [math.cos(a) for a in ALPHA], [math.sin(a) for a in ALPHA]


def dh_transform(theta: float, i: int) -> np.ndarray:
    """``(4, 4)`` transform of DH row ``i`` at joint angle ``theta``: Rz Tz Tx Rx."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa, a = _CA[i], _SA[i], _A[i]
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, _D[i]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def fk(q: np.ndarray) -> np.ndarray:
    """Flange pose ``(4, 4)`` in the arm's base frame for joints ``q (6,)``."""
    t = np.eye(4)
    for i in range(6):
        t = t @ dh_transform(float(q[i]), i)
    return t


def _inv(t: np.ndarray) -> np.ndarray:
    out = np.empty((4, 4))
    rt = t[:3, :3].T
    out[:3, :3] = rt
    out[:3, 3] = -rt @ t[:3, 3]
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


def _clip1(x: float) -> float:
    return min(1.0, max(-1.0, x))


def ik_all(
    t06: np.ndarray, q6_default: float = 0.0, tol: float = 1e-9, check: bool = True
) -> np.ndarray:
    """All closed-form joint solutions ``(k, 6)`` (k <= 8) reaching flange pose ``t06``.

    ``q6_default`` is used for the last joint at the wrist singularity (sin q5 = 0).
    Angles are in (-pi, pi]; returns shape ``(0, 6)`` when the pose is out of reach.
    ``check=False`` skips the FK check that drops numerically bad solutions near the boundary.
    """
    t06 = np.asarray(t06, dtype=np.float64)
    d4, d6 = _D[3], _D[5]
    a2, a3 = _A[1], _A[2]
    m = t06.tolist()
    p05x, p05y = m[0][3] - d6 * m[0][2], m[1][3] - d6 * m[1][2]  # wrist-2 centre
    r05 = math.hypot(p05x, p05y)
    if r05 < d4 - tol:
        return np.zeros((0, 6))
    phi = math.acos(_clip1(d4 / max(r05, 1e-12)))
    psi = math.atan2(p05y, p05x)
    t60 = _inv(t06).tolist()
    inv_t34 = _inv(dh_transform(0.0, 3))
    sols = []
    for q1 in (psi + phi + math.pi / 2, psi - phi + math.pi / 2):
        s1, c1 = math.sin(q1), math.cos(q1)
        t16 = _inv(dh_transform(q1, 0)) @ t06
        c5 = (m[0][3] * s1 - m[1][3] * c1 - d4) / d6
        if abs(c5) > 1.0 + 1e-9:
            continue
        q5a = math.acos(_clip1(c5))
        for q5 in (q5a, -q5a):
            s5 = math.sin(q5)
            if abs(s5) < 1e-9:
                q6 = q6_default
            else:
                q6 = math.atan2(
                    (-t60[1][0] * s1 + t60[1][1] * c1) / s5,
                    (t60[0][0] * s1 - t60[0][1] * c1) / s5,
                )
            t14 = t16 @ _inv(dh_transform(q5, 4) @ dh_transform(q6, 5)) @ inv_t34
            # t14 here is frame 1 -> frame 3'(before q4), whose origin is the wrist-1 centre.
            px, py = float(t14[0, 3]), float(t14[1, 3])
            r2 = px * px + py * py
            c3 = (r2 - a2 * a2 - a3 * a3) / (2 * a2 * a3)
            if abs(c3) > 1.0 + 1e-9:
                continue
            q3a = math.acos(_clip1(c3))
            for q3 in (q3a, -q3a):
                q2 = math.atan2(py, px) - math.atan2(a3 * math.sin(q3), a2 + a3 * math.cos(q3))
                t13 = dh_transform(q2, 1) @ dh_transform(q3, 2)
                r34 = _inv(t13) @ t14  # rotation about z by q4
                q4 = math.atan2(float(r34[1, 0]), float(r34[0, 0]))
                sols.append([q1, q2, q3, q4, q5, q6])
    if not sols:
        return np.zeros((0, 6))
    out = np.array(sols)
    out = (out + np.pi) % (2 * np.pi) - np.pi
    if not check:
        return out
    # Drop numerically bad solutions (clipped acos near the workspace boundary).
    good = [s for s in out if np.allclose(fk(s), t06, atol=1e-6)]
    return np.array(good).reshape(-1, 6)


def ik_nearest(t06: np.ndarray, q_now: np.ndarray) -> np.ndarray | None:
    """The in-limits IK solution ``(6,)`` closest to ``q_now (6,)``, or ``None`` if unreachable.

    Each angle is shifted by multiples of 2 pi to the value nearest the current joint that
    stays within the joint limits, so the wrist never unwinds a full turn needlessly.
    """
    q_now = np.asarray(q_now, dtype=np.float64)
    t06 = np.asarray(t06, dtype=np.float64)
    sols = ik_all(t06, q6_default=float(q_now[5]), check=False)
    if len(sols) == 0:
        return None
    sols = sols + 2 * np.pi * np.round((q_now - sols) / (2 * np.pi))
    for _ in range(2):  # pull back inside the limits if the shift overshot
        sols = np.where(sols > LIMITS, sols - 2 * np.pi, sols)
        sols = np.where(sols < -LIMITS, sols + 2 * np.pi, sols)
    cost = np.sum((sols - q_now) ** 2, axis=1)
    cost[np.any(np.abs(sols) > LIMITS + 1e-9, axis=1)] = np.inf
    for i in np.argsort(cost, kind="stable"):  # nearest first; FK-check only what we return
        if not np.isfinite(cost[i]):
            break
        if np.allclose(fk(sols[i]), t06, atol=1e-6):
            return sols[i]
    return None
