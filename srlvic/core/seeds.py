"""The seeds of a trial: every one is derived from the one trial seed and a purpose path
(`derived_seed`), so the streams of training, evaluation, warm-up actions, network initialisation,
batch sampling, the probe and the audit are independent. The bottom of srlvic.core: the episode
loop, the training state, the probe and the tools all draw from here (D-ARCH-8)."""

from __future__ import annotations

import numpy as np

# Purposes of the seeds derived from the one trial seed (np.random.SeedSequence entropy suffix).
TRAIN_ENV, EVAL_ENV, NUMPY, AGENTS, BATCHES, EXPLORATION = range(6)


def derived_seed(seed: int, *purpose: int) -> int:
    """A 31-bit seed derived from the trial seed and a purpose path, independent across purposes."""
    return int(np.random.SeedSequence([int(seed), *map(int, purpose)]).generate_state(1)[0] >> 1)
