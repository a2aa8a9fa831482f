"""Damped-least-squares inverse kinematics for the start configuration (S5).

Solves for the arm joints that put a site at a target position and orientation, from a fixed
initial guess (so the result depends only on the target: same seed, same trajectory). Works on raw
mujoco model/data and restores nothing: the caller sets the full state afterwards.
"""

from __future__ import annotations

import mujoco
import numpy as np

# Solver constants (not task parameters): convergence tolerance on the stacked position/rotation
# error, iteration cap and Levenberg-Marquardt damping of the least-squares step.
IK_TOLERANCE = 1e-7
IK_MAX_ITERATIONS = 200
IK_DAMPING = 1e-3


def solve_site_pose(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    site_id: int,
    qpos_ids: np.ndarray,
    dof_ids: np.ndarray,
    target_pos: np.ndarray,
    target_quat: np.ndarray,
    q_init: np.ndarray,
    tol: float = IK_TOLERANCE,
    max_iter: int = IK_MAX_ITERATIONS,
    damping: float = IK_DAMPING,
) -> tuple[np.ndarray, float]:
    """Return (q, final error norm). Raises RuntimeError if it does not converge."""
    q = np.array(q_init, dtype=float)
    lo = model.jnt_range[model.dof_jntid[dof_ids], 0]
    hi = model.jnt_range[model.dof_jntid[dof_ids], 1]
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    err = np.zeros(6)
    quat = np.zeros(4)
    rv = np.zeros(3)
    norm = np.inf
    for _ in range(max_iter):
        data.qpos[qpos_ids] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        err[:3] = target_pos - data.site_xpos[site_id]
        mujoco.mju_mat2Quat(quat, data.site_xmat[site_id])
        if np.dot(quat, target_quat) < 0:
            quat = -quat
        mujoco.mju_subQuat(rv, target_quat, quat)
        err[3:] = data.site_xmat[site_id].reshape(3, 3) @ rv
        norm = float(np.linalg.norm(err))
        if norm < tol:
            return q, norm
        mujoco.mj_jacSite(model, data, jacp, jacr, site_id)
        J = np.vstack([jacp[:, dof_ids], jacr[:, dof_ids]])
        dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), err)
        q = np.clip(q + dq, lo, hi)
    if norm > 1e-4:
        raise RuntimeError(f"IK did not converge (error {norm:.2e}) for target {target_pos}")
    return q, norm
