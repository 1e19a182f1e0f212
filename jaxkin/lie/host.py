"""Host-side SE(3) helpers in NumPy float64, for building and checking models.

Internal module (used by `jaxkin.model.dh`, `poe`, `urdf`, `jaxkin.robots` and the
closed-form IK model extraction): these run on the host while a model is parsed or
inspected, on concrete Python or NumPy values, never under `jax.jit`. Every function returns a
fresh float64 array. The traced, batched, dtype-keeping versions are `jaxkin.lie.so3` and
`jaxkin.lie.se3`.

Conventions are those of jaxkin: 4x4 homogeneous transforms, 6x6 adjoints in
(omega, v) block order (Modern Robotics).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["rot_x", "rot_y", "rot_z", "rot_axis", "trans", "inverse", "adjoint", "dh_transform",
           "quat_wxyz", "quat_wxyz_to_rotation"]


def _planar(i: int, j: int, t: float) -> np.ndarray:
    """4x4 rotation by t in the (i, j) coordinate plane: e_i -> cos t e_i + sin t e_j."""
    c, s = np.cos(t), np.sin(t)
    T = np.eye(4)
    T[i, i], T[i, j], T[j, i], T[j, j] = c, -s, s, c
    return T


def rot_x(t: float) -> np.ndarray:
    """Rotation by t (radians) about x, as a (4, 4) transform."""
    return _planar(1, 2, t)


def rot_y(t: float) -> np.ndarray:
    """Rotation by t (radians) about y, as a (4, 4) transform."""
    return _planar(2, 0, t)


def rot_z(t: float) -> np.ndarray:
    """Rotation by t (radians) about z, as a (4, 4) transform."""
    return _planar(0, 1, t)


def rot_axis(axis, angle: float) -> np.ndarray:
    """Rotation by `angle` about `axis` (normalised here; nonzero), Rodrigues' formula.

    R = I + sin(t) K + (1 - cos t) K^2 with K = [axis / |axis|] (MR eq. 3.51).

    Args:
        axis: (3,) rotation axis.
        angle: radians.
    Returns:
        (4, 4) transform with zero translation.
    """
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)
    return T


def trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """Pure translation by (x, y, z), as a (4, 4) transform (``trans(*p)`` for a 3-vector)."""
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def inverse(T) -> np.ndarray:
    """Inverse of a rigid transform, [[R^T, -R^T p], [0, 1]] (MR eq. 3.64); (4, 4) -> (4, 4)."""
    T = np.asarray(T, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def adjoint(T) -> np.ndarray:
    """Adjoint [[R, 0], [[p] R, R]] of a transform, mapping twists (omega, v) (MR eq. 3.83).

    Args:
        T: (4, 4) rigid transform.
    Returns:
        (6, 6) adjoint matrix.
    """
    T = np.asarray(T, dtype=np.float64)
    R, p = T[:3, :3], T[:3, 3]
    p_hat = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[3:, 3:] = R
    Ad[3:, :3] = p_hat @ R
    return Ad


def dh_transform(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    """Standard Denavit-Hartenberg link transform Rz(theta) Tz(d) Tx(a) Rx(alpha).

    Written out (Handbook of Robotics, 2nd ed., eq. 1.58; Spong et al. eq. 3.10):
    [[ct, -st ca,  st sa, a ct], [st, ct ca, -ct sa, a st], [0, sa, ca, d], [0, 0, 0, 1]].

    Args:
        a: link length (along the new x).
        alpha: link twist (radians, about the new x).
        d: link offset (along the old z).
        theta: joint angle (radians, about the old z).
    Returns:
        (4, 4) transform from frame i-1 to frame i.
    """
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def quat_wxyz(R) -> np.ndarray:
    """Unit quaternion [w, x, y, z] with w >= 0 of a 3x3 rotation matrix.

    Shepperd's method: the largest of 1 + trace and 1 + 2 R_ii - trace goes under the root,
    so the division is by at least 1/2 and no branch loses precision.
    """
    R = np.asarray(R, np.float64)
    t = np.trace(R)
    k = int(np.argmax([t, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2 * math.sqrt(1 + t)
        q = [s / 4, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i, j, m = k - 1, k % 3, (k + 1) % 3
        s = 2 * math.sqrt(max(1 + R[i, i] - R[j, j] - R[m, m], 0.0))
        v = [0.0, 0.0, 0.0]
        v[i] = s / 4
        v[j] = (R[j, i] + R[i, j]) / s
        v[m] = (R[m, i] + R[i, m]) / s
        q = [(R[m, j] - R[j, m]) / s, *v]
    q = np.asarray(q) / np.linalg.norm(q)
    return -q if q[0] < 0 else q


def quat_wxyz_to_rotation(q) -> np.ndarray:
    """3x3 rotation matrix of a quaternion [w, x, y, z] (normalised first; nonzero)."""
    w, x, y, z = np.asarray(q, np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
