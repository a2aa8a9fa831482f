"""The SRL-VIC maze task as dm_control composer entities (S1-S15)."""

import os

# Nothing here renders (the scene is viewed with `python -m mujoco.viewer`), and on a headless
# machine dm_control's automatic OpenGL probe only prints GLFW/X11 warnings. A user's own
# MUJOCO_GL setting wins; srlvic.tools.render, which does render, chooses a backend itself unless
# the user set one (MUJOCO_GL_DEFAULTED).
MUJOCO_GL_DEFAULTED = "MUJOCO_GL" not in os.environ
os.environ.setdefault("MUJOCO_GL", "disable")
