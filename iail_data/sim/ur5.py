"""UR5 kinematics: forward kinematics from the published DH parameters and a numerical inverse for the experts."""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

# Universal Robots' published DH parameters for the UR5 (metres, radians).
DH_D = np.array([0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823])
DH_A = np.array([0.0, -0.425, -0.39225, 0.0, 0.0, 0.0])
DH_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])
TOOL_LENGTH = 0.15  # flange to the gripper's fingertip centre
# Elbow up, wrist down: the usual ready pose above the table.
READY_POSE = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])


def forward_kinematics(q: np.ndarray, tool_length: float = TOOL_LENGTH) -> tuple[np.ndarray, np.ndarray]:
    """Tool-centre positions (..., 3) and rotations (..., 3, 3) in the base frame for joint angles (..., 6)."""
    q = np.asarray(q, dtype=float)
    shape = q.shape[:-1]
    t = np.broadcast_to(np.eye(4), (*shape, 4, 4)).copy()
    for i in range(6):
        ct, st = np.cos(q[..., i]), np.sin(q[..., i])
        ca, sa = np.cos(DH_ALPHA[i]), np.sin(DH_ALPHA[i])
        a = np.zeros((*shape, 4, 4))
        a[..., 0, 0], a[..., 0, 1], a[..., 0, 2], a[..., 0, 3] = ct, -st * ca, st * sa, DH_A[i] * ct
        a[..., 1, 0], a[..., 1, 1], a[..., 1, 2], a[..., 1, 3] = st, ct * ca, -ct * sa, DH_A[i] * st
        a[..., 2, 1], a[..., 2, 2], a[..., 2, 3] = sa, ca, DH_D[i]
        a[..., 3, 3] = 1.0
        t = t @ a
    rot = t[..., :3, :3]
    pos = t[..., :3, 3] + rot[..., :, 2] * tool_length
    return pos, rot


def tool_yaw(rot: np.ndarray) -> np.ndarray:
    """Heading of the gripper's closing axis (tool x) projected on the table plane."""
    return np.arctan2(rot[..., 1, 0], rot[..., 0, 0])


def grasp_rotation(yaw: float) -> np.ndarray:
    """Tool pointing straight down with its closing axis at `yaw`."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


def inverse_kinematics(position: np.ndarray, yaw: float, q0: np.ndarray) -> tuple[np.ndarray, float]:
    """Joint angles reaching `position` with the tool down at `yaw`, started from q0; returns (q, position error).

    scipy's least-squares solver does the numerical work; the UR5's closed-form inverse has eight branches and we only
    ever want the one next to the current pose.
    """
    target_rot = grasp_rotation(yaw)

    def residuals(q: np.ndarray) -> np.ndarray:  # (..., 6) -> (..., 12)
        pos, rot = forward_kinematics(q)
        return np.concatenate([(pos - position) * 10.0, (rot - target_rot).reshape(*rot.shape[:-2], 9)], -1)

    def jacobian(q: np.ndarray) -> np.ndarray:
        # One batched forward-kinematics call for all six finite differences.
        eps = 1e-6
        r = residuals(np.vstack([q, q + np.eye(6) * eps]))
        return ((r[1:] - r[0]) / eps).T

    sol = least_squares(residuals, q0, jac=jacobian, method="lm", xtol=1e-9, ftol=1e-9, max_nfev=200)
    pos, _ = forward_kinematics(sol.x)
    return sol.x, float(np.linalg.norm(pos - position))
