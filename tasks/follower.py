"""The centreline follower's move: the scripted policy of `tasks.follow` (feasibility), the
demonstrations of the offline data (`tasks.demonstrations`, D-LEARN-5) and the lead-in of a
demonstration start (`tasks.env`, D-START-2). Pure geometry on a Layout: no simulator here."""

from __future__ import annotations

import numpy as np

LOOKAHEAD = 0.03  # m: the default centreline look-ahead of the follower's target


def follower_move(layout, xy: np.ndarray, dp: float, lookahead: float) -> np.ndarray:
    """dP (m) of one scripted action: towards the centreline point `lookahead` ahead of the
    projection of `xy`, at most `dp` long and never beyond the goal."""
    s = layout.progress(xy)
    target = layout.point_at(min(s + lookahead, layout.length))
    d = target - xy
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        return np.zeros(2)
    if s + lookahead >= layout.length:  # last stretch: stop at the goal
        return d / n * min(dp, n)
    return d / n * dp
