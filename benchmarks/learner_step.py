"""The task learner's cost per environment step: `quick`'s SAC set against CrossQ (D-LEARN-12)
and against REDQ's ensemble (D-LEARN-13).

Times the SAC updates one environment step runs (batch 256, 1 torch thread), in the same process
with the repeats interleaved: `quick`'s set, 10 compiled updates per step of the LayerNorm SAC at
width 64 (D-LEARN-11), against CrossQ's critic at one eager update per step with the actor every
third (`experiments/studies/crossq.py`), at width 256 (the study's) and 64, and against `quick`'s
set with REDQ's ten critic heads, the target on two of them (`agent.critic_heads = 10`). The
compile is done before the timing. Keys: `step_ms_<set>` (median milliseconds of one step's
updates) and `quick_over_<set>` (quick's time over the set's: above 1, the set costs less per
step).

    python benchmarks/learner_step.py --json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from benchmarks.learner_update import ACT, OBS, make_batch  # noqa: E402
from srlvic.agents.sac import SAC  # noqa: E402

KW = dict(lr=3e-4, gamma=0.9, tau=0.005, alpha=0.2, learn_alpha=True, seed=0)
# name: (width, updates per step, SAC keyword arguments)
SETS = {
    "quick": (64, 10, dict(compile_after=0, critic_layernorm=True)),
    "crossq_w256": (256, 1, dict(critic="crossq", policy_delay=3, adam_beta1=0.5)),
    "crossq_w64": (64, 1, dict(critic="crossq", policy_delay=3, adam_beta1=0.5)),
    "redq10_w64": (64, 10, dict(compile_after=0, critic_layernorm=True, critic_heads=10)),
}


def one_step(sac: SAC, updates: int):
    def run(batch):
        for _ in range(updates):
            sac.update(batch)
    return run


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--steps", type=int, default=20, help="environment steps per repeat")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(1)
    batch = make_batch(args.batch, 0)
    fns = {}
    for name, (width, updates, kw) in SETS.items():
        fns[name] = one_step(SAC(OBS, ACT, width, **KW, **kw), updates)
        fns[name](batch)  # the compile (quick) and a warm-up
    times = {name: [] for name in fns}
    for _ in range(args.repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            for _ in range(args.steps):
                fn(batch)
            times[name].append((time.perf_counter() - t0) / args.steps)
    med = {name: statistics.median(v) for name, v in times.items()}
    result = {f"step_ms_{name}": t * 1e3 for name, t in med.items()}
    result |= {f"quick_over_{name}": med["quick"] / t for name, t in med.items() if name != "quick"}
    result.update(batch=args.batch, repeats=args.repeats, steps=args.steps,
                  torch=torch.__version__)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:28s} {v:.3f}" if isinstance(v, float) else f"{k:28s} {v}")


if __name__ == "__main__":
    main()
