"""Episode video of a trial: `python -m srlvic.video --run=TRIAL_DIR [--episode=final|N]
[--layout=NAME] [--out=ep.mp4] [--gif=ep.gif] [--camera=top|perspective] [--width=480
--height=360] [--fps=10] [--max_steps=K] [--overwrite]`.

Two sources, named in the summary line:
- `--episode=final` (default): the trained policy. Loads the trial's final checkpoint as
  `srlvic.evaluate` does and simulates one deterministic test episode (gate on) with the start
  of the final test's first episode (evaluation.csv row 0); `--layout` tests another layout.
- `--episode=N`: a replay of recorded training episode N from steps.csv, for trials without a
  checkpoint. A kinematic replay, not a new simulation: each frame poses the arm by IK at the
  recorded tip position and the balls at their recorded centres (at their start when steps.csv
  holds no ball columns); forces, stiffness, target, risk and recovery are the recorded values.
  steps.csv has no row for the start state, so the replay begins after the first action.

Frames are rendered headless through MuJoCo's offscreen renderer (`srlvic.tools.render`: MUJOCO_GL
chosen automatically, EGL then OSMesa) with the impedance overlays drawn in, and written as MP4
(imageio + imageio-ffmpeg, H.264) and, with --gif, as a looping GIF. --out defaults to
`TRIAL_DIR/video_final.mp4` or `video_ep<N>.mp4`, where `analysis.report` links it; an existing
output is only replaced with --overwrite. Every user error is one line and exit status 2, before
any work.

Cost (docs/benchmarks.md, `python benchmarks/render_video.py`): rendering dominates; a 150-step
episode at the default 480x360 took 10-13 s to render (68-87 ms per frame, software OpenGL) and
about 20 s for the whole command on a loaded 2-core machine.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from srlvic.core import records
from srlvic.run import config_checks
from srlvic.run.cli import LaunchError, check_writable_dir, fail, require, run_app
from srlvic.run.identity import load_trial_config
from srlvic.tools.evaluate import apply_layout, load_trial, refuse_existing

ENDS = (("success", "success: goal reached"), ("violation", "violation: |F| over the limit"),
        ("left_entrance", "left through the entrance"))


def parse_episode(text: str) -> str | int:
    """'final' or a training episode number >= 0; ValueError naming the flag otherwise."""
    if str(text).strip() == "final":
        return "final"
    try:
        episode = int(text)
    except ValueError:
        episode = -1
    if episode < 0:
        raise ValueError(f"--episode={text}: give 'final' (the trained policy) or a recorded "
                         "training episode number >= 0")
    return episode


def default_out(run: str, episode: str | int) -> str:
    return os.path.join(run, "video_final.mp4" if episode == "final" else f"video_ep{episode}.mp4")


def _float_row(row: dict[str, str]) -> dict[str, float]:
    out = {}
    for k, v in row.items():
        out[k] = {"True": 1.0, "False": 0.0}.get(v, None)
        if out[k] is None:
            out[k] = float(v) if v not in ("", None) else math.nan
    return out


def _balls(row: dict[str, float]) -> list[tuple[float, float]] | None:
    n = sum(1 for k in row if k.startswith("ball") and k.endswith("_x"))
    return [(row[f"ball{i}_x"], row[f"ball{i}_y"]) for i in range(n)] if n else None


def _command(row: dict[str, Any] | None) -> dict[str, float] | None:
    if row is None:
        return None
    keys = ("kx_star", "ky_star", "dpx", "dpy", "risk")
    return {**{k: float(row[k]) for k in keys}, "recovery": bool(float(row["recovery"]))}


def end_text(row: dict[str, Any], horizon: int) -> str:
    """The episode's end as the last frame says it."""
    for key, text in ENDS:
        if bool(float(row.get(key, 0) or 0)):
            return text
    return f"horizon: {horizon} actions"


def recorded_episodes(run: str) -> dict[int, list[dict[str, float]]]:
    """steps.csv rows by episode, each sorted by step (floats)."""
    by_episode: dict[int, list[dict[str, float]]] = {}
    for row in records.read_csv_rows(Path(run) / records.STEPS_CSV):
        r = _float_row(row)
        by_episode.setdefault(int(r["episode"]), []).append(r)
    for rows in by_episode.values():
        rows.sort(key=lambda r: r["step"])
    return by_episode


def _span(episodes: Sequence[int]) -> str:
    e = sorted(episodes)
    return "none" if not e else ", ".join(map(str, e)) if len(e) <= 8 else (
        f"{', '.join(map(str, e[:4]))}, ..., {', '.join(map(str, e[-3:]))}")


def check_source(run: str, config, episode: str | int, layout: str | None):
    """LaunchError unless the episode can be rendered: a finished trial's final checkpoint for
    'final' (its agents are returned), the episode's rows in steps.csv for N (on the trial's own
    layout; None is returned)."""
    from srlvic.core import checkpoints, trainer

    if episode == "final":
        if not checkpoints.existing(Path(run) / trainer.CHECKPOINT):
            raise LaunchError(
                f"--run={run}: no checkpoint to run the trained policy; give --episode=N to "
                f"replay a recorded episode from steps.csv (recorded: "
                f"{_span(list(recorded_episodes(run)))})")
        apply_layout(config, layout)
        return load_trial(run)[1]
    if layout and layout != config.task.layout:
        raise LaunchError(f"--layout={layout}: a recorded episode replays on the trial's own "
                          f"layout ({config.task.layout}); drop --layout or use --episode=final")
    recorded = list(recorded_episodes(run))
    if episode not in recorded:
        raise LaunchError(f"--episode={episode}: not in {run}/steps.csv (recorded episodes: "
                          f"{_span(recorded)})")
    return None


def policy_frames(config, agents, env) -> tuple[list, str]:
    """Frames of one deterministic test episode of the final model (see the docstring)."""
    import numpy as np

    from srlvic.core import trainer
    from srlvic.tools.render import Frame

    states: list[dict[str, Any]] = []

    def snapshot() -> None:
        task = env.task
        states.append({"qpos": env.physics.data.qpos.copy(), "tip": task.position[:2].copy(),
                       "balls": [tuple(b[:2]) for b in task.ball_positions()],
                       "force": task.wrench[:3].copy()})

    steps: list[dict[str, Any]] = []
    rows = trainer.evaluate_policy(config, agents, env, 1, seed_base=trainer.FINAL_TEST_SEED_BASE,
                                   steps_out=steps, before_step=snapshot)
    snapshot()  # the state after the last action
    total, end = len(steps), end_text(rows[0], int(config.task.horizon))
    frames = [Frame(step=k, total=total, tip_xy=tuple(s["tip"]), balls_xy=s["balls"],
                    force_xy=tuple(s["force"][:2]), force_norm=float(np.linalg.norm(s["force"])),
                    qpos=s["qpos"], command=_command(steps[k] if k < total else None),
                    end=end if k == total else "")
              for k, s in enumerate(states)]
    return frames, f"trained policy, final-test start 0 on {config.task.layout}: {end}"


def replay_frames(run: str, config, episode: int) -> tuple[list, str]:
    """Frames of a kinematic replay of recorded training episode `episode` (see the docstring)."""
    from srlvic.tools.render import Frame

    rows = recorded_episodes(run)[episode]
    outcome = {int(float(r["episode"])): r for r in records.read_csv_rows(
        Path(run) / records.EPISODES_CSV)}.get(episode, {})
    end = end_text(outcome, int(config.task.horizon)) if outcome else ""
    total = int(rows[-1]["step"])
    if config.task.ball_count and _balls(rows[0]) is None:
        print(f"warning: {run}/steps.csv holds no ball positions; the balls are drawn at their "
              "start", file=sys.stderr)
    frames = [Frame(step=int(r["step"]), total=total, tip_xy=(r["px"], r["py"]),
                    balls_xy=_balls(r), force_xy=(r["fx"], r["fy"]),
                    force_norm=math.sqrt(r["fx"] ** 2 + r["fy"] ** 2 + r["fz"] ** 2),
                    command=_command(rows[i + 1] if i + 1 < len(rows) else None),
                    end=end if i + 1 == len(rows) else "")
              for i, r in enumerate(rows)]
    return frames, f"replay of recorded training episode {episode} (kinematic): {end or '?'}"


def _write_atomic(path: str, write) -> None:
    """`write(tmp)` on a temp file beside `path` with the same suffix, then rename onto it."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".video-", suffix=Path(path).suffix, dir=folder)
    os.close(fd)
    try:
        os.chmod(tmp, records.FILE_MODE)  # mkstemp's 0600 -> what the umask gives other files
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_mp4(path: str, frames: Sequence, fps: float) -> None:
    import imageio.v2 as imageio

    def write(tmp: str) -> None:
        with imageio.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264",
                                pixelformat="yuv420p", macro_block_size=8,
                                ffmpeg_log_level="error") as w:
            for f in frames:
                w.append_data(f)

    _write_atomic(path, write)


def write_gif(path: str, frames: Sequence, fps: float) -> None:
    import imageio.v3 as iio
    import numpy as np

    _write_atomic(path, lambda tmp: iio.imwrite(tmp, np.stack(frames), extension=".gif",
                                                duration=1000.0 / fps, loop=0))


def check_outputs(out: str, gif: str | None, overwrite: bool) -> None:
    for path, suffix, flag in [(out, ".mp4", "--out"), (gif, ".gif", "--gif")]:
        if path is None:
            continue
        if not path.lower().endswith(suffix):
            raise LaunchError(f"{flag}={path}: must end in {suffix}")
        check_writable_dir(os.path.dirname(os.path.abspath(path)), flag)
        refuse_existing(path, overwrite)


def make_video(run: str, episode: str | int, out: str | None = None, gif: str | None = None,
               layout: str | None = None, camera: str = "top", width: int = 480,
               height: int = 360, fps: float = 10.0, max_steps: int = 0,
               overwrite: bool = False) -> dict[str, Any]:
    """Checks everything, then renders and writes; returns a summary (paths, frames, times)."""
    config = load_trial_config(run)
    agents = check_source(run, config, episode, layout)
    out = out or default_out(run, episode)
    check_outputs(out, gif, overwrite)
    from srlvic.core import trainer
    from srlvic.tools import render

    try:
        backend = render.choose_gl()
    except render.GLError as e:
        raise LaunchError(str(e)) from None
    t0 = time.perf_counter()
    print(f"video: {'running the episode' if episode == 'final' else 'reading the episode'}, "
          f"then rendering its frames ({backend})", file=sys.stderr, flush=True)
    env = trainer.make_env(config, trainer.eval_env_seed(int(config.seed)))
    frames, source = (policy_frames(config, agents, env) if episode == "final"
                      else replay_frames(run, config, episode))
    if max_steps > 0:
        frames = [f for f in frames if f.step <= max_steps]
    t1 = time.perf_counter()
    print(f"video: rendering {len(frames)} frames", file=sys.stderr, flush=True)
    images = render.render_frames(env, config, frames, width, height, camera)
    t2 = time.perf_counter()
    write_mp4(out, images, fps)
    if gif:
        write_gif(gif, images, fps)
    return {"out": out, "gif": gif, "frames": len(images), "source": source, "gl": backend,
            "episode_s": t1 - t0, "render_s": t2 - t1, "write_s": time.perf_counter() - t2}


def _define_flags() -> None:
    from absl import flags

    flags.DEFINE_string("run", None, "Trial directory (DIR/<config.name>/seed_<n>/).")
    flags.DEFINE_string("episode", "final", "'final': the trained policy (needs a checkpoint); "
                        "N: replay recorded training episode N from steps.csv.")
    flags.DEFINE_string("layout", None, "With --episode=final: another layout to run on.")
    flags.DEFINE_string("out", None, "MP4 file (default TRIAL_DIR/video_final.mp4 or "
                        "video_ep<N>.mp4).")
    flags.DEFINE_string("gif", None, "Also write a looping GIF here.")
    flags.DEFINE_enum("camera", "top", ["top", "perspective"], "Top-down or perspective view.")
    flags.DEFINE_integer("width", 480, "Frame width in pixels (a multiple of 8).")
    flags.DEFINE_integer("height", 360, "Frame height in pixels (a multiple of 8).")
    flags.DEFINE_float("fps", 10.0, "Frames per second (one frame per action; 5 = real time).")
    flags.DEFINE_integer("max_steps", 0, "Render only up to step K (0 = the whole episode).",
                         lower_bound=0)
    flags.DEFINE_boolean("overwrite", False, "Replace existing output files.")
    require("run", "a trial directory")
    for name in ("width", "height"):
        flags.register_validator(name, lambda v: 64 <= v <= 4096 and v % 8 == 0,
                                 message="must be a multiple of 8 between 64 and 4096 (the video "
                                 "encoder's block size)")
    flags.register_validator("fps", lambda v: 0 < v <= 120, message="must be in (0, 120]")


def _check_flags(FLAGS) -> str | int:
    if FLAGS.layout is not None and config_checks.layout_name(FLAGS.layout):
        fail(f"--layout={FLAGS.layout!r}: " + config_checks.layout_name(FLAGS.layout))
    try:
        return parse_episode(FLAGS.episode)
    except ValueError as e:
        fail(str(e))
    return "final"


def main(argv: Sequence[str]) -> None:
    from absl import flags

    FLAGS = flags.FLAGS
    if len(argv) > 1:
        fail(f"unexpected arguments: {' '.join(argv[1:])}")
    episode = _check_flags(FLAGS)
    try:
        s = make_video(FLAGS.run, episode, FLAGS.out, FLAGS.gif, FLAGS.layout, FLAGS.camera,
                       FLAGS.width, FLAGS.height, FLAGS.fps, FLAGS.max_steps, FLAGS.overwrite)
    except LaunchError as e:
        fail(str(e))
    extra = f" + {s['gif']}" if s["gif"] else ""
    print(f"{s['out']}{extra}: {s['frames']} frames, {s['source']}; MUJOCO_GL={s['gl']}, "
          f"episode {s['episode_s']:.1f} s, render {s['render_s']:.1f} s, "
          f"write {s['write_s']:.1f} s", file=sys.stderr)


def run() -> None:
    run_app(_define_flags, main)


if __name__ == "__main__":
    run()
