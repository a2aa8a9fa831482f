"""Offscreen frames of the maze task with the impedance drawn in (srlvic.video, D-VID-1..4).

`choose_gl()` picks MuJoCo's headless OpenGL backend before `mujoco` is first imported: the
user's MUJOCO_GL if set, else EGL, else OSMesa (both from the system's Mesa packages), each tried
in a throw-away subprocess, since PyOpenGL fixes its platform at its first import. `FrameRenderer`
draws with `mujoco.Renderer` on its own copy of the task's model and its own MjData: the
simulation is never touched and dm_control's render contexts (whose executor printed `cannot
schedule new futures after shutdown` at exit) are never created.

Overlays of one `Frame`, drawn on the frame (PIL) at points projected through the render camera
at the walls' top height:
- the commanded stiffness K* of the next action as an ellipse at the peg, semi-axes proportional
  to (Kx*, Ky*), task.k_max drawn at one channel width; purple for a task action, red when the
  recovery policy acted;
- the motion target x_d = x + dP of that action as a black arrow from the peg (true length);
- the measured contact force on the peg (x, y) as an arrow, `FORCE_SCALE` m per N, coloured from
  green (0 N) through yellow to red at task.force_threshold (red beyond it);
- text: the step counter, |F| against the threshold, the risk of the task action against
  eps_risk and whether the recovery policy acted (Recovery RL trials), the episode's end.
- the maze's entrance (a green bar across the channel) and goal (a gold ring), labelled.
The top view looks straight down (image right = +x, up = +y, as the trajectory figures) without
the arm, which hangs above the peg and would hide the maze (D-VID-5): the peg is drawn with a
white ring around it instead. Its frame is cropped to the maze: inside the --width x --height
bound it takes the maze's own aspect, with the text in a band above it and the key below, so no
part of the picture is empty floor or background. No shadows (no depth cue from above, and a
third of the cost of a frame in software OpenGL).
"""

from __future__ import annotations

import copy
import dataclasses
import os
import subprocess
import sys
from collections.abc import Sequence

import numpy as np

BACKENDS = ("egl", "osmesa")
CAMERAS = ("top", "perspective")
FORCE_SCALE = 0.002  # m of arrow per N: the 25 N threshold is a 5 cm arrow
ARM_GROUP = 1  # the Panda's visual capsules (tasks/panda.py): left out of the top view
BOX_MARGIN = 0.03  # m of floor shown around the maze's walls, entrance and goal (top view)
# The longest text line a frame shows (its width sets the narrowest frame of the top view).
LONGEST_LINE = "step 150/150  |F| 25.0 N (limit 25 N)"
KEY = "ellipse: stiffness K*   black arrow: target dP   coloured arrow: force"  # bottom line
_PROBE = (
    "import mujoco\n"
    "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\".1\"/></worldbody>"
    "</mujoco>')\n"
    "r = mujoco.Renderer(m, 16, 16)\nr.update_scene(mujoco.MjData(m))\nr.render()\nr.close()\n"
)


class GLError(RuntimeError):
    """No headless OpenGL backend works; the message names the fix."""


def _gl_env(backend: str) -> dict[str, str]:
    return {"MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}


def probe_backend(backend: str) -> str | None:
    """None if MuJoCo renders one frame with `backend` in a fresh process, else the last line."""
    env = dict(os.environ, **_gl_env(backend))
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                           text=True, timeout=60)
    except subprocess.TimeoutExpired:
        return "timed out"
    if r.returncode == 0:
        return None
    lines = [ln.strip() for ln in r.stderr.splitlines() if ln.strip()]
    return lines[-1] if lines else f"exit status {r.returncode}"


def choose_gl() -> str:
    """Sets MUJOCO_GL (and PYOPENGL_PLATFORM) to a working headless backend and returns it;
    GLError when none works. Must run before this process imports mujoco."""
    if "mujoco" in sys.modules:  # too late to choose: use what the process has
        return os.environ.get("MUJOCO_GL", "")
    import tasks  # its import defaults MUJOCO_GL to "disable"; that default is not a choice

    wanted = "" if tasks.MUJOCO_GL_DEFAULTED else os.environ.get("MUJOCO_GL", "").strip().lower()
    candidates = (wanted,) if wanted else BACKENDS
    errors = []
    for backend in candidates:
        why = probe_backend(backend)
        if why is None:
            os.environ.update(_gl_env(backend))
            return backend
        errors.append(f"{backend}: {why}")
    raise GLError(
        f"no headless OpenGL for MuJoCo (MUJOCO_GL={'/'.join(candidates)} failed: "
        f"{'; '.join(errors)}); install Mesa (Debian: apt-get install libegl1 libosmesa6)"
        + (" or unset MUJOCO_GL" if wanted else ""))


@dataclasses.dataclass
class Frame:
    """What one video frame shows: the state after `step` actions and the next action's command.

    `qpos`: the full simulated state, or None for a kinematic replay (the arm is posed by IK at
    `tip_xy`, the balls at `balls_xy`). Maze frame, metres, newtons."""

    step: int
    total: int
    tip_xy: tuple[float, float]
    balls_xy: list[tuple[float, float]] | None
    force_xy: tuple[float, float]
    force_norm: float
    qpos: np.ndarray | None = None
    command: dict[str, float] | None = None  # kx_star, ky_star, dpx, dpy, risk, recovery
    end: str = ""  # on the last frame: success / violation / left the entrance / horizon


def force_colour(force: float, threshold: float) -> tuple[float, float, float]:
    """Green at 0 N, yellow at half the threshold, red at and beyond it."""
    u = min(max(force / threshold, 0.0), 1.0)
    return (min(1.0, 2 * u), min(1.0, 2 * (1 - u)), 0.0)


class FrameRenderer:
    """RGB frames (height, width, 3) of a MazeEnv's scene with the overlays of the docstring."""

    def __init__(self, env, config, width: int, height: int, camera: str = "top"):
        import mujoco

        if camera not in CAMERAS:
            raise ValueError(f"camera must be one of {CAMERAS}")
        self._mj, self._task = mujoco, env.task
        self.k_max, self.threshold = float(config.task.k_max), float(config.task.force_threshold)
        self.eps_risk = float(config.agent.eps_risk)
        self.recovery = config.agent.algorithm == "recovery_rl"
        self.width_m = float(config.task.channel_width)
        self.peg_radius = float(config.task.peg_radius)
        self.maze = env.layout.as_dict()
        self.lo, self.hi = maze_box(self.maze, BOX_MARGIN if camera == "top" else 0.05)
        self.text_size = max(10, height // 28)
        aspect = float((self.hi - self.lo)[0] / (self.hi - self.lo)[1]) if camera == "top" else 0
        if aspect:  # room for the longest text line (more floor shown beside the maze)
            aspect = max(aspect, min(width, _text_width(self.text_size) + 8)
                         / max(height - 4.0 * self.text_size, 16))
        self.key = [KEY]
        for _ in range(3):  # the key wraps to the scene's width, which its band height sets
            self.bands = (int(self.text_size * 2.6) + 4,
                          int((self.text_size - 2) * 1.2 * len(self.key)) + 2)
            self.scene_w, self.scene_h = scene_size(width, height - sum(self.bands), aspect)
            self.key = _wrap(KEY.split("   "), _font(max(8, self.text_size - 3)), self.scene_w - 6)
        self.out_h = -(-(self.scene_h + sum(self.bands)) // 8) * 8  # MP4 blocks of 8 pixels
        model = copy.copy(env.physics.model.ptr)  # visual edits stay on the copy
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), self.scene_w)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), self.scene_h)
        self.model, self.data = model, mujoco.MjData(model)
        self.renderer = mujoco.Renderer(model, self.scene_h, self.scene_w)
        self.option = mujoco.MjvOption()
        if camera == "top":  # straight down, shadows add no depth cue and cost 3x per frame
            self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            self.option.geomgroup[ARM_GROUP] = 0
        self.top = camera == "top"
        self.camera = self._camera(env, camera, self.scene_w / self.scene_h)
        self.z_rel = float(config.task.wall_height)  # overlays at the walls' top
        self._q = None

    def _camera(self, env, kind: str, aspect: float):
        mj = self._mj
        lo, hi = self.lo, self.hi
        cam = mj.MjvCamera()
        cam.type = mj.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = env.task.arena.to_world([*(lo + hi) / 2, 0.0])
        half_fov = np.deg2rad(float(self.model.vis.global_.fovy)) / 2
        half = max((hi - lo)[1] / 2, (hi - lo)[0] / 2 / aspect)
        cam.distance = half / np.tan(half_fov)
        if kind == "top":  # image right = +x, up = +y, the trajectory figures' view
            cam.elevation, cam.azimuth = -90.0, 90.0
        else:
            cam.elevation, cam.azimuth = -45.0, 135.0
            cam.distance *= 1.2
        return cam

    def _state(self, frame: Frame) -> None:
        if frame.qpos is not None:
            self.data.qpos[:] = frame.qpos
            self._mj.mj_kinematics(self.model, self.data)
        else:
            self._q = self._task.pose(self.data, frame.tip_xy, frame.balls_xy, self._q)

    def project(self, points_maze: np.ndarray) -> np.ndarray:
        """Pixel (u, v) of maze-frame points (n, 2) at the overlay height, through the camera
        of the last update_scene (MuJoCo's glFrustum: half-width 0 = from the aspect)."""
        cam = self.renderer.scene.camera[0]
        # camera[0] and [1] are the stereo eyes, ipd apart; a mono render uses their midpoint.
        eye = (np.asarray(cam.pos) + np.asarray(self.renderer.scene.camera[1].pos)) / 2
        pts = np.column_stack([points_maze, np.zeros(len(points_maze))])
        world = pts + self._task.arena.origin + np.array([0.0, 0.0, self.z_rel])
        fwd, up = np.asarray(cam.forward), np.asarray(cam.up)
        right = np.cross(fwd, up)
        v = world - eye
        depth = v @ fwd
        h, w = self.renderer.height, self.renderer.width
        bottom, top = float(cam.frustum_bottom), float(cam.frustum_top)
        half_w = float(cam.frustum_width) or (top - bottom) / 2 * w / h
        x = (v @ right) * cam.frustum_near / depth
        y = (v @ up) * cam.frustum_near / depth
        ndc_x = (x - float(cam.frustum_center)) / half_w
        ndc_y = (y - bottom) / (top - bottom) * 2 - 1
        return np.column_stack([(ndc_x + 1) / 2 * w, (1 - ndc_y) / 2 * h])

    def _arrow(self, draw, start, vec, width: int, rgba) -> None:
        """An arrow from maze point `start` along `vec` (m), head a fifth of its pixel length."""
        if float(np.hypot(*vec)) < 1e-4:
            return
        a, b = self.project(np.array([start, np.add(start, vec)]))
        d = b - a
        n = float(np.hypot(*d))
        if n < 2:
            return
        d /= n
        head = max(4.0, min(0.35 * n, 3.0 * width + 4))
        side = np.array([-d[1], d[0]]) * head * 0.5
        base = b - d * head
        draw.line([tuple(a), tuple(base)], fill=rgba, width=width)
        draw.polygon([tuple(b), tuple(base + side), tuple(base - side)], fill=rgba)

    def _overlays(self, image: np.ndarray, frame: Frame) -> np.ndarray:
        from PIL import Image, ImageDraw

        base = Image.fromarray(image).convert("RGBA")
        layer = Image.new("RGBA", base.size, (0, 0, 0, 0))
        draw = ImageDraw.Draw(layer)
        tip = np.asarray(frame.tip_xy, float)
        c = frame.command
        if c is not None:
            t = np.linspace(0, 2 * np.pi, 48, endpoint=False)
            ax, ay = (self.width_m * c[k] / self.k_max for k in ("kx_star", "ky_star"))
            ring = self.project(tip + np.column_stack([ax * np.cos(t), ay * np.sin(t)]))
            rgb = (220, 40, 40) if c["recovery"] else (110, 70, 230)
            draw.polygon([tuple(p) for p in ring], fill=(*rgb, 70), outline=(*rgb, 255),
                         width=2)
            self._arrow(draw, tip, (c["dpx"], c["dpy"]), 3, (15, 15, 15, 255))
        f = np.asarray(frame.force_xy, float) * FORCE_SCALE
        rgb = tuple(int(255 * v) for v in force_colour(frame.force_norm, self.threshold))
        self._arrow(draw, tip, f, 4, (*rgb, 255))
        if self.top:
            self._landmarks(draw, tip)
        return np.asarray(Image.alpha_composite(base, layer).convert("RGB"))

    def _landmarks(self, draw, tip: np.ndarray) -> None:
        """The entrance (a green bar across the channel), the goal (a gold ring) and a white ring
        around the peg, which the top view shows without the arm."""
        font = _font(max(9, self.text_size - 2))
        entrance = np.asarray(self.maze["entrance"], float)
        heading = np.asarray(self.maze.get("entrance_dir", (0.0, 1.0)), float)
        across = np.array([-heading[1], heading[0]]) * self.width_m / 2
        a, b = self.project(np.array([entrance - across, entrance + across]))
        draw.line([tuple(a), tuple(b)], fill=(0, 170, 110, 255), width=4)
        at = (b[0] + 4, min(max(b[1] - self.text_size, 1), self.scene_h - self.text_size))
        draw.text(at, "entrance", fill=(0, 120, 80, 255), font=font, stroke_width=2,
                  stroke_fill=(255, 255, 255, 255))
        goal = np.asarray(self.maze["goal"], float)
        g, edge = self.project(np.array([goal, goal + (self.width_m / 3, 0.0)]))
        r = max(4.0, float(np.hypot(*(edge - g))))
        draw.ellipse([g[0] - r, g[1] - r, g[0] + r, g[1] + r], outline=(230, 160, 0, 255),
                     width=3)
        at = (g[0] + r + 3, min(max(g[1] - self.text_size / 2, 1), self.scene_h - self.text_size))
        draw.text(at, "goal", fill=(170, 110, 0, 255), font=font, stroke_width=2,
                  stroke_fill=(255, 255, 255, 255))
        p, rim = self.project(np.array([tip, tip + (self.peg_radius * 1.8, 0.0)]))
        r = max(3.0, float(np.hypot(*(rim - p))))
        draw.ellipse([p[0] - r, p[1] - r, p[0] + r, p[1] + r], outline=(255, 255, 255, 255),
                     width=2)

    def render(self, frame: Frame) -> np.ndarray:
        """The RGB frame of `frame` (uint8, height x width x 3)."""
        self._state(frame)
        self.renderer.update_scene(self.data, self.camera, scene_option=self.option)
        image = self._overlays(self.renderer.render(), frame)
        return self._text(image, frame)

    def _text(self, scene: np.ndarray, frame: Frame) -> np.ndarray:
        """The scene between a band of two text lines above it and the key below it."""
        from PIL import Image, ImageDraw

        img = Image.new("RGB", (self.scene_w, self.out_h), (0, 0, 0))
        img.paste(Image.fromarray(scene), (0, self.bands[0]))
        draw = ImageDraw.Draw(img)
        size = self.text_size
        font = _font(size)
        white, red = (255, 255, 255), (255, 90, 90)
        over = frame.force_norm > self.threshold
        first = [(f"step {frame.step}/{frame.total}  ", white),
                 (f"|F| {frame.force_norm:4.1f} N (limit {self.threshold:g} N)",
                  red if over else white)]
        second = []
        c = frame.command
        if c is not None and self.recovery:
            acted = "recovery acted" if c["recovery"] else "task action"
            second.append((f"risk {c['risk']:.3f} (eps {self.eps_risk:g}): {acted}   ",
                           red if c["recovery"] else white))
        if frame.end:
            second.append((frame.end, (255, 220, 60)))
        for row, parts in enumerate((first, second)):
            x, y = 4, 2 + row * int(size * 1.25)
            for text, colour in parts:
                draw.text((x, y), text, fill=colour, font=font)
                x += int(draw.textlength(text, font=font))
        for row, text in enumerate(self.key):
            draw.text((4, self.bands[0] + self.scene_h + int(row * (size - 2) * 1.2)), text,
                      fill=(230, 230, 230), font=_font(max(8, size - 3)))
        return np.asarray(img)

    def close(self) -> None:
        self.renderer.close()


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType sizes
        return ImageFont.load_default()


def _text_width(size: int) -> int:
    from PIL import Image, ImageDraw

    return int(ImageDraw.Draw(Image.new("RGB", (1, 1))).textlength(LONGEST_LINE, font=_font(size)))


def _wrap(parts: Sequence[str], font, width: int) -> list[str]:
    """`parts` joined into as few lines as fit `width` pixels in `font`."""
    from PIL import Image, ImageDraw

    draw, lines = ImageDraw.Draw(Image.new("RGB", (1, 1))), []
    for part in parts:
        if lines and draw.textlength(lines[-1] + "   " + part, font=font) <= width:
            lines[-1] += "   " + part
        else:
            lines.append(part)
    return lines


def maze_box(maze: dict, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) maze-frame corners of the walls, the entrance and the goal, plus `margin` (m)."""
    points = [maze["entrance"], maze["goal"]]  # the path may leave the walls' box
    for w in maze["walls"]:  # each wall's four corners at its yaw
        c, s = np.cos(w.get("yaw", 0.0)), np.sin(w.get("yaw", 0.0))
        for dx in (-w["half_length"], w["half_length"]):
            for dy in (-w["half_thickness"], w["half_thickness"]):
                points.append((w["center"][0] + c * dx - s * dy, w["center"][1] + s * dx + c * dy))
    points = np.asarray(points, dtype=float)
    return points.min(axis=0) - margin, points.max(axis=0) + margin


def scene_size(width: int, height: int, aspect: float) -> tuple[int, int]:
    """The largest (w, h), multiples of 8, inside width x height with w / h = `aspect` (0 = the
    whole bound)."""
    w, h = float(width), float(max(height, 16))
    if aspect > 0:
        w, h = (w, w / aspect) if aspect > w / h else (h * aspect, h)
    return max(16, int(w) // 8 * 8), max(16, int(h) // 8 * 8)


def render_frames(env, config, frames: Sequence[Frame], width: int, height: int,
                  camera: str = "top") -> list[np.ndarray]:
    """Every frame rendered; the GL context is freed before returning."""
    renderer = FrameRenderer(env, config, width, height, camera)
    try:
        return [renderer.render(f) for f in frames]
    finally:
        renderer.close()
