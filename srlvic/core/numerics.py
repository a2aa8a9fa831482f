"""Bitwise-stable CPU numerics (`agent.reproducible`, D-REPRO-1..3): the same seed gives the same
records on any x86-64 machine, not only on the one that made them.

torch picks its CPU kernels by the instruction set it finds (`ATEN_CPU_CAPABILITY`: default, avx2,
avx512), MKL picks its own code path per CPU, and inductor (the compiled update path) compiles
vector code for the build machine with `-march=native`; each choice rounds differently, so the
same seed diverges from the first update on another CPU. With the setting, before torch is
first imported:
- `ATEN_CPU_CAPABILITY=default`: torch's portable kernels, which every x86-64 CPU runs, and
  inductor's scalar code (it reads the same variable);
- `MKL_CBWR=COMPATIBLE`: MKL's conditional numerical reproducibility, its SSE2 code path;
- `TORCHINDUCTOR_CPP_MARCH=x86-64` (x86-64 machines): compiled code for the baseline ISA, not
  for this CPU;
- `OMP_NUM_THREADS` = `MKL_NUM_THREADS` = `agent.torch_threads`;
and after it: `torch.use_deterministic_algorithms(True)` and `torch.set_num_threads`.

The environment must be set before torch loads, so the launcher sets it in the process that runs
the trial before it imports the trainer (`prepare`), and the pool's workers import torch only in
`run_one`. A process whose torch was loaded earlier with other values cannot honour the setting;
`prepare` says so in one warning (the run is still deterministic on this machine). Not pinned:
glibc's libm picks FMA variants of exp/log by CPU (docs/decisions.md D-REPRO-2).
"""

from __future__ import annotations

import os
import platform
import sys
from collections.abc import Callable

# What agent.reproducible sets before torch loads (the thread counts come from the config).
ENV = {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE"}
X86_ENV = {"TORCHINDUCTOR_CPP_MARCH": "x86-64"}


def wanted_env(agent_cfg) -> dict[str, str]:
    """The environment agent.reproducible asks for ({} when it is off)."""
    if not bool(agent_cfg.get("reproducible", False)):
        return {}
    threads = str(int(agent_cfg.torch_threads))
    env = {**ENV, "OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}
    if platform.machine() in ("x86_64", "AMD64"):
        env.update(X86_ENV)
    return env


def set_env(agent_cfg) -> dict[str, str | None]:
    """Sets agent.reproducible's environment unless torch is loaded already; returns what it
    could not set (name -> the value in force), {} when all is in place (or the setting is off).
    Imports nothing: the launcher calls it before anything loads torch."""
    env = wanted_env(agent_cfg)
    differs = {k: os.environ.get(k) for k, v in env.items() if os.environ.get(k) != v}
    if "torch" in sys.modules:
        return differs
    os.environ.update(env)
    return {}


def prepare(agent_cfg, warn: Callable[[str], None] | None = None) -> bool:
    """Sets the environment of agent.reproducible before torch loads, then torch's own switches;
    returns whether the setting is in effect in this process."""
    env = wanted_env(agent_cfg)
    if not env:
        return False
    missing = set_env(agent_cfg)
    if missing and warn is not None:
        warn("agent.reproducible: torch was loaded in this process before its settings "
             f"({', '.join(f'{k}={env[k]}' for k in missing)}) could apply; this run's "
             "numbers are this machine's")
    import torch

    torch.use_deterministic_algorithms(True)
    torch.set_num_threads(int(agent_cfg.torch_threads))
    return not missing


def record() -> dict[str, str | None]:
    """The numerics this process runs with, for the run record (config.json `numerics`)."""
    keys = (*ENV, *X86_ENV, "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    out: dict[str, str | None] = {k: os.environ.get(k) for k in keys}
    if "torch" in sys.modules:
        import torch

        out["torch_cpu_capability"] = torch.backends.cpu.get_cpu_capability()
    return out
