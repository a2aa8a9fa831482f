"""Updates per second of srlvic's learner against the Recovery-RL-style reference (S39).

Times one SAC update (obs 9, act 4) and one Q_risk + recovery update (wrench 6 of obs 9, act 4) at
batch 256, hidden 256, 1 torch thread, for srlvic and `reference_update.py` in the same process:
repeats interleave ours/reference, each repeat times `--calls` calls, the median repeat counts.
Also reports the share of CPU time spent in matrix multiplies (torch.profiler).

    python benchmarks/learner_update.py --json   # {"speedup_sac": ..., "speedup_risk": ..., ...}
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from reference_update import ReferenceQRisk, ReferenceSAC  # noqa: E402

from srlvic.agents import update_risk  # noqa: E402
from srlvic.agents.recovery import RecoveryPolicy  # noqa: E402
from srlvic.agents.sac import SAC  # noqa: E402
from srlvic.agents.safety_critic import SafetyCritic  # noqa: E402

MATMUL_OPS = {"aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm"}
OBS, WRENCH, ACT = 9, 6, 4


def make_batch(batch: int, seed: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "obs": torch.randn(batch, OBS, generator=g),
        "act": torch.rand(batch, ACT, generator=g) * 2 - 1,
        "rew": torch.randn(batch, generator=g),
        "cost": (torch.rand(batch, generator=g) < 0.3).float(),
        "next_obs": torch.randn(batch, OBS, generator=g),
        "mask": (torch.rand(batch, generator=g) > 0.1).float(),
    }


def build(hidden: int, learn_alpha: bool):
    kw = dict(lr=3e-4, gamma=0.9, tau=0.005, alpha=0.2, learn_alpha=learn_alpha, seed=0)
    sac = SAC(OBS, ACT, hidden, **kw)
    critic = SafetyCritic(WRENCH, ACT, hidden, lr=3e-4, gamma_risk=0.65, tau_risk=2e-4, seed=1)
    recovery = RecoveryPolicy(WRENCH, ACT, hidden, lr=3e-4, init_std=0.1, seed=2)
    ref_sac = ReferenceSAC(OBS, ACT, hidden, **kw)
    ref_risk = ReferenceQRisk(WRENCH, ACT, hidden, 3e-4, 0.65, 2e-4, 0.1, seed=1)
    return {
        "sac": (lambda b: sac.update(b), lambda b: ref_sac.update_parameters(b)),
        "risk": (
            lambda b: update_risk(critic, recovery, sac, b),
            lambda b: ref_risk.update_parameters(b, ref_sac.policy, ref_sac.generator),
        ),
    }


def time_calls(fn, batch, calls: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        fn(batch)
    return (time.perf_counter() - t0) / calls


def matmul_share(fn, batch, calls: int) -> float:
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
        for _ in range(calls):
            fn(batch)
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events)
    return sum(e.self_cpu_time_total for e in events if e.key in MATMUL_OPS) / max(total, 1e-9)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--calls", type=int, default=30)
    p.add_argument("--warmup", type=int, default=10)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--learn_alpha", action="store_true")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    batch = make_batch(args.batch, 0)
    fns = build(args.hidden, args.learn_alpha)
    for ours, ref in fns.values():
        time_calls(ours, batch, args.warmup)
        time_calls(ref, batch, args.warmup)
    times = {f"{n}_{w}": [] for n in fns for w in ("ours", "ref")}
    for _ in range(args.repeats):
        for name, (ours, ref) in fns.items():
            times[f"{name}_ours"].append(time_calls(ours, batch, args.calls))
            times[f"{name}_ref"].append(time_calls(ref, batch, args.calls))
    med = {k: statistics.median(v) for k, v in times.items()}
    result = {
        "speedup_sac": med["sac_ref"] / med["sac_ours"],
        "speedup_risk": med["risk_ref"] / med["risk_ours"],
        **{f"updates_per_s_{k}": 1.0 / v for k, v in med.items()},
        **{
            f"matmul_share_{name}_{who}": matmul_share(fn, batch, 5)
            for name, pair in fns.items()
            for who, fn in zip(("ours", "ref"), pair, strict=True)
        },
        "batch": args.batch,
        "hidden": args.hidden,
        "threads": args.threads,
        "repeats": args.repeats,
        "calls": args.calls,
        "torch": torch.__version__,
    }
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:32s} {v:.3f}" if isinstance(v, float) else f"{k:32s} {v}")


if __name__ == "__main__":
    main()
