"""THE time of a trial (D-UX-4), one definition for the console, DONE, the report and the study
table: offline stage (collection or cache load, pre-training) + training + final test, each summed
over every run of the trial (resumes included). The safety-critic probe and process start-up are
not part of it.

The trainer writes the parts into DONE as `time_s` = {offline, training, final_test, total}.
DONE summaries written before `time_s` existed give training (`train_wall_time_s`) and training +
final test (`wall_time_s`), and no offline part.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

PARTS = ("offline", "training", "final_test", "total")


def trial_time(done: Mapping[str, Any]) -> dict[str, float | None]:
    """The parts and total of a trial's time from its DONE summary (None where not recorded)."""
    parts = done.get("time_s")
    if isinstance(parts, Mapping):
        return {k: float(parts[k]) for k in PARTS}
    total, training = done.get("wall_time_s"), done.get("train_wall_time_s")
    return {"offline": None, "training": None if training is None else float(training),
            "final_test": None if training is None or total is None
            else float(total) - float(training),
            "total": None if total is None else float(total)}
