"""The start pose by our IK (tasks.ik) against dm_control's qpos_from_site_pose (D-ARCH-12).

python scripts/compare_start_ik.py: at 10 centreline points of the default layout, both solve for
the arm joints that put the peg tip at its start pose, from the home configuration; prints whether
dm_control's solver converged, the largest and smallest joint difference, and the time each took.
"""

from __future__ import annotations

import time

import numpy as np
from dm_control.utils import inverse_kinematics

from experiments import base
from tasks import ik
from tasks.env import MazeEnv
from tasks.panda import HOME_QPOS


def main() -> None:
    cfg = base.get_config()
    env = MazeEnv(cfg.task, cfg.controller, seed=0)
    env.reset()
    task, physics = env.task, env._env.physics
    m, d = task._m, task._d
    site = m.site(task._tip_id).name
    joints = [m.joint(j).name for j in task._joint_ids]
    diffs, ours_s, theirs_s, converged = [], 0.0, 0.0, True
    for s in np.linspace(0.02, 0.6, 10):
        xy = task.layout.point_at(s)
        target = task._arena.to_world([xy[0], xy[1], task.cfg.tip_height])
        t0 = time.perf_counter()
        q_ours, _ = ik.solve_site_pose(m, d, task._tip_id, task._qpos_ids, task._dof_ids, target,
                                       task.quat_d, HOME_QPOS)
        ours_s += time.perf_counter() - t0
        other = physics.copy(share_model=True)
        other.data.qpos[task._qpos_ids] = HOME_QPOS
        t0 = time.perf_counter()
        result = inverse_kinematics.qpos_from_site_pose(
            other, site, target_pos=target, target_quat=task.quat_d, joint_names=joints,
            tol=ik.IK_TOLERANCE, max_steps=ik.IK_MAX_ITERATIONS, inplace=True)
        theirs_s += time.perf_counter() - t0
        converged &= bool(result.success)
        diffs.append(float(np.abs(q_ours - result.qpos[task._qpos_ids]).max()))
    print(f"dm_control converged at all 10: {converged}; largest joint difference "
          f"{max(diffs):.4f} rad, smallest {min(diffs):.4f} rad; time ours {ours_s * 1e3:.1f} ms, "
          f"dm_control {theirs_s * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
