"""Updates per second of srlvic's learner against the Recovery-RL-style reference (S39).

Times one SAC update (obs 9, act 4) and one Q_risk + recovery update (wrench 6 of obs 9, act 4) at
batch 256, 1 torch thread, at hidden 256 (the paper's width) and 64 (the quick protocol's), for
four paths in the same process: srlvic compiled (`agent.compile`, the default: inductor's C++
wrapper, D-PERF-4), the same graphs with inductor's Python wrapper (`compiled_py`, the form before
D-PERF-4; `cpp_wrapper_gain_*` = its time over the default's), srlvic eager, and
`reference_update.py`. Repeats interleave the paths (and a bare B x H x H matrix multiply, for the
GEMM rate); each repeat times `--calls` calls, the median repeat counts. The first compiled call
(the compile) is timed on its own and not counted. Also reports the share of CPU time spent in
matrix multiplies (torch.profiler; the C++ wrapper calls them past the profiler, so the compiled
path's share is read on `compiled_py`, which runs the same kernels) and the GEMM floor: the
update's matmul FLOPs over the measured GEMM rate.

    python benchmarks/learner_update.py --json   # {"speedup_sac": ..., "speedup_sac_w64": ...}
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import torch

# Run as a script or a module, from this checkout (not whichever srlvic is installed).
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from benchmarks.reference_update import ReferenceQRisk, ReferenceSAC  # noqa: E402
from srlvic.agents import gradient, update_risk  # noqa: E402
from srlvic.agents.recovery import RecoveryPolicy  # noqa: E402
from srlvic.agents.sac import SAC  # noqa: E402
from srlvic.agents.safety_critic import SafetyCritic  # noqa: E402

MATMUL_OPS = {"aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm"}
OBS, WRENCH, ACT = 9, 6, 4
PATHS = ("compiled", "compiled_py", "eager", "ref")
UPDATES = ("sac", "risk")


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


def _ours(hidden: int, learn_alpha: bool, compile_after: int | None):
    kw = dict(lr=3e-4, gamma=0.9, tau=0.005, alpha=0.2, learn_alpha=learn_alpha, seed=0)
    sac = SAC(OBS, ACT, hidden, **kw, compile_after=compile_after)
    critic = SafetyCritic(
        WRENCH, ACT, hidden, lr=3e-4, gamma_risk=0.65, tau_risk=2e-4, seed=1,
        compile_after=compile_after,
    )
    recovery = RecoveryPolicy(WRENCH, ACT, hidden, lr=3e-4, init_std=0.1, seed=2)
    return sac.update, lambda b: update_risk(critic, recovery, sac, b)


def build(hidden: int, learn_alpha: bool) -> dict[str, dict[str, object]]:
    """{update: {path: fn(batch)}}; the compiled learners compile from their first update."""
    kw = dict(lr=3e-4, gamma=0.9, tau=0.005, alpha=0.2, learn_alpha=learn_alpha, seed=0)
    ref_sac = ReferenceSAC(OBS, ACT, hidden, **kw)
    ref_risk = ReferenceQRisk(WRENCH, ACT, hidden, 3e-4, 0.65, 2e-4, 0.1, seed=1)
    fns = {name: {} for name in UPDATES}
    for path, after in (("compiled", 0), ("compiled_py", 0), ("eager", None)):
        fns["sac"][path], fns["risk"][path] = _ours(hidden, learn_alpha, after)
    for name in UPDATES:  # the compiled path with inductor's Python wrapper (before D-PERF-4)
        fns[name]["compiled_py"] = _python_wrapper(fns[name]["compiled_py"])
    fns["sac"]["ref"] = ref_sac.update_parameters
    fns["risk"]["ref"] = lambda b: ref_risk.update_parameters(b, ref_sac.policy, ref_sac.generator)
    return fns


def _python_wrapper(update):
    def run(batch):
        with gradient.compile_options(cpp_wrapper=False):
            return update(batch)
    return run


def time_calls(fn, batch, calls: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        fn(batch)
    return (time.perf_counter() - t0) / calls


def profile(fn, batch, calls: int) -> tuple[float, float, object]:
    """(matmul share of CPU time, matmul FLOPs per call, the profiler) over `calls` calls."""
    with torch.profiler.profile(
        activities=[torch.profiler.ProfilerActivity.CPU], with_flops=True
    ) as prof:
        for _ in range(calls):
            fn(batch)
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events)
    matmul = [e for e in events if e.key in MATMUL_OPS]
    share = sum(e.self_cpu_time_total for e in matmul) / max(total, 1e-9)
    return share, sum(e.flops for e in matmul) / calls, prof


def measure_width(hidden: int, args) -> tuple[dict, dict]:
    """All figures of one width (keys without suffix) and the profilers of the compiled path."""
    batch = make_batch(args.batch, 0)
    fns = build(hidden, args.learn_alpha)
    out: dict = {}
    for name in UPDATES:  # the first compiled call compiles; timed alone, not counted below
        for path, key in (("compiled", "compile_s"), ("compiled_py", "compile_py_s")):
            t0 = time.perf_counter()
            fns[name][path](batch)
            out[f"{key}_{name}"] = time.perf_counter() - t0
    x, w = torch.randn(args.batch, hidden), torch.randn(hidden, hidden)
    gemm = lambda _: torch.mm(x, w)  # noqa: E731  (the B x H x H product that dominates)
    for paths in fns.values():
        for fn in paths.values():
            time_calls(fn, batch, args.warmup)
    times = {f"{n}_{p}": [] for n in UPDATES for p in PATHS} | {"gemm": []}
    for _ in range(args.repeats):
        for name, paths in fns.items():
            for path, fn in paths.items():
                times[f"{name}_{path}"].append(time_calls(fn, batch, args.calls))
        times["gemm"].append(time_calls(gemm, None, args.calls * 20))
    med = {k: statistics.median(v) for k, v in times.items()}
    gemm_rate = 2 * args.batch * hidden * hidden / med.pop("gemm")
    out["gemm_gflop_per_s"] = gemm_rate / 1e9
    profs = {}
    for name, paths in fns.items():
        out[f"speedup_{name}"] = med[f"{name}_ref"] / med[f"{name}_compiled"]
        out[f"speedup_{name}_eager"] = med[f"{name}_ref"] / med[f"{name}_eager"]
        out[f"cpp_wrapper_gain_{name}"] = med[f"{name}_compiled_py"] / med[f"{name}_compiled"]
        for path, fn in paths.items():
            out[f"updates_per_s_{name}_{path}"] = 1.0 / med[f"{name}_{path}"]
            share, flops, prof = profile(fn, batch, 5)
            out[f"matmul_share_{name}_{path}"] = share
            if path == "eager":  # the FLOPs of our algorithm (the compiled path runs the same)
                floor = flops / gemm_rate
                out[f"matmul_gflop_{name}"] = flops / 1e9
                out[f"gemm_floor_ms_{name}"] = floor * 1e3
            if path == "compiled":
                profs[name] = prof
        for path in PATHS:
            out[f"floor_over_time_{name}_{path}"] = floor / med[f"{name}_{path}"]
    return out, profs


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--widths", type=int, nargs="+", default=[256, 64])
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--calls", type=int, default=30)
    p.add_argument("--warmup", type=int, default=10)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--learn_alpha", action="store_true")
    p.add_argument("--profile", action="store_true", help="print the compiled path's op tables")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    result: dict = {}
    for hidden in args.widths:
        suffix = "" if hidden == 256 else f"_w{hidden}"  # the paper's width keeps the plain keys
        figures, profs = measure_width(hidden, args)
        result.update({f"{k}{suffix}": v for k, v in figures.items()})
        if args.profile:
            for name, prof in profs.items():
                print(f"--- compiled {name}, hidden {hidden}, 5 calls")
                print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=12))
    result.update(batch=args.batch, widths=args.widths, threads=args.threads,
                  repeats=args.repeats, calls=args.calls, torch=torch.__version__)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:36s} {v:.3f}" if isinstance(v, float) else f"{k:36s} {v}")


if __name__ == "__main__":
    main()
