"""The console's line around a one-off torch.compile of a learner update (D-UX-2), shared by the
offline pre-training and the trainer."""

from __future__ import annotations

import time

# Update functions this process has compiled (torch.compile keeps them for the process's life),
# keyed by the update and the shapes that would make it compile again.
_COMPILED: set[tuple] = set()


def compile_starts(key: tuple, compile_after: int | None, opt, on_stage) -> float | None:
    """The console's line before a one-off torch.compile (D-UX-2): if the next update of `key`
    (name, shapes) is its first compiled one in this process, says so and returns the start time
    (for its 'compile_done' line), else None."""
    from srlvic.agents import gradient

    if compile_after is None or key in _COMPILED or not gradient.use_compiled(compile_after, opt):
        return None
    _COMPILED.add(key)
    on_stage("compile", {"update": key[0]})
    return time.perf_counter()


def compile_done(key: tuple, start: float | None, on_stage) -> None:
    if start is not None:
        on_stage("compile_done", {"update": key[0], "seconds": time.perf_counter() - start})


def risk_key(agents, batch_size: int) -> tuple:
    return ("safety critic", batch_size, sum(p.numel() for p in agents.safety_critic._online))
