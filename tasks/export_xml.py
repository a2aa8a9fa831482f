"""Write the compiled maze scene as one MJCF file (S38).

    python -m tasks.export_xml OUT.xml [--config=experiments/base.py[:variant]] [--config.task.x=y]
    python -m mujoco.viewer --mjcf=OUT.xml
"""

from __future__ import annotations

import mujoco
from absl import app, flags

from tasks import cli

FLAGS = flags.FLAGS


def export(task_cfg, controller_cfg, path: str) -> str:
    from tasks.maze_task import MazeTask

    task = MazeTask(task_cfg, controller_cfg)
    xml = task.root_entity.mjcf_model.to_xml_string()
    model = mujoco.MjModel.from_xml_string(xml)  # prove it compiles stand-alone
    mujoco.mj_saveLastXML(path, model)
    return path


def main(argv):
    if len(argv) != 2:
        cli.fail("usage: python -m tasks.export_xml OUT.xml [--config=...]")
    config = cli.resolved_config()
    try:
        path = export(config.task, config.controller, argv[1])
    except (ValueError, KeyError, AttributeError, TypeError) as err:
        cli.fail(str(err))
    print(path)


if __name__ == "__main__":
    cli.define_config_flag()
    app.run(main, flags_parser=cli.flags_parser)
