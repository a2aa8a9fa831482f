"""Cost of an episode video (srlvic.video): rendering and encoding a 150-step episode.

    python benchmarks/render_video.py [--json] [--steps=150] [--width=480 --height=360]
        [--camera=top|perspective]

Simulates `--steps` actions of the quick protocol's task (a fixed action along the channel, so the
peg meets the wall and the force arrow shows; the simulation is not timed), then times
`srlvic.tools.render.render_frames` (state, overlays, text) and the MP4 write (imageio-ffmpeg,
H.264), as `python -m srlvic.video` runs them. Reports seconds in all and milliseconds per frame,
and the OpenGL backend chosen.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from srlvic.tools import render  # noqa: E402  (chooses MUJOCO_GL before mujoco is imported)


def simulate(config, steps: int):
    """(env, frames) of `steps` actions of a fixed action; the horizon is lifted to `steps`."""
    import numpy as np

    from srlvic.core import trainer

    config.task.horizon = steps
    env = trainer.make_env(config, 0)
    env.reset()
    frames = []
    action = np.array([0.0, 0.5, 0.2, 0.6])  # Kx, Ky, dPx, dPy (normalised)
    for k in range(steps + 1):
        task = env.task
        frames.append(render.Frame(
            step=k, total=steps, tip_xy=tuple(task.position[:2]),
            balls_xy=[tuple(b[:2]) for b in task.ball_positions()],
            force_xy=tuple(task.wrench[:2]), force_norm=float(np.linalg.norm(task.wrench[:3])),
            qpos=env.physics.data.qpos.copy(),
            command={"kx_star": 650.0, "ky_star": 825.0, "dpx": 0.006, "dpy": 0.018,
                     "risk": 0.1, "recovery": False}))
        if k < steps:
            _, _, terminated, _, _ = env.step(action)
            if terminated:  # keep the frame count: start over
                env.reset()
    return env, frames


def measure(steps: int, width: int, height: int, camera: str) -> dict:
    from experiments.srl_vic import get_config
    from srlvic.tools.video import write_mp4

    backend = render.choose_gl()
    config = get_config("quick")
    env, frames = simulate(config, steps)
    t0 = time.perf_counter()
    images = render.render_frames(env, config, frames, width, height, camera)
    t1 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "ep.mp4")
        write_mp4(path, images, 10.0)
        t2 = time.perf_counter()
        size = os.path.getsize(path)
    return {
        "frames": len(images), "width": width, "height": height, "camera": camera,
        "gl": backend, "render_s": t1 - t0, "render_ms_per_frame": 1e3 * (t1 - t0) / len(images),
        "mp4_write_s": t2 - t1, "mp4_bytes": size, "total_s": t2 - t0,
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.python_version()}",
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true")
    p.add_argument("--steps", type=int, default=150)
    p.add_argument("--width", type=int, default=480)
    p.add_argument("--height", type=int, default=360)
    p.add_argument("--camera", choices=render.CAMERAS, default="top")
    a = p.parse_args()
    try:
        result = measure(a.steps, a.width, a.height, a.camera)
    except render.GLError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    if a.json:
        print(json.dumps(result))
    else:
        print(f"{result['frames']} frames {a.width}x{a.height} ({a.camera}, MUJOCO_GL="
              f"{result['gl']}): render {result['render_s']:.1f} s "
              f"({result['render_ms_per_frame']:.0f} ms/frame), MP4 {result['mp4_write_s']:.1f} s")


if __name__ == "__main__":
    main()
