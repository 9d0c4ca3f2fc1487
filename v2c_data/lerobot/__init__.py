"""LeRobotDataset v3.0 in and out: ``export --format lerobot`` (and ``--update``), ``import --format lerobot``.

- :func:`export_lerobot`: one episode per video, the clips' commands as the tasks of their
  frames, videos copied by packets into MP4 (:mod:`v2c_data.lerobot.export`);
- :func:`import_lerobot`: episodes become videos, task / subtask runs become clips
  (:mod:`v2c_data.lerobot.imports`);
- :func:`update_lerobot`: the commands written back into the dataset they came from, the
  language only (:mod:`v2c_data.lerobot.update`).

LeRobot itself is not needed (its pins do not fit this project's torch); the check that
LeRobot loads what we write runs in a second virtualenv (``bench/lerobot/``, README).
"""

from .export import export_lerobot
from .imports import import_lerobot
from .update import update_lerobot

__all__ = ["export_lerobot", "import_lerobot", "update_lerobot"]
