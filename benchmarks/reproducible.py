"""The cost of `agent.reproducible` (D-REPRO-1): learner updates per second with and without it.

One update = one SAC update plus one Q_risk + recovery update on the same batch size, the unit of
`agent.updates_per_step` in a Recovery RL trial, at the quick protocol's width (64) and the
paper's batch (256), one torch thread. Each setting runs in a fresh process (the setting must be
in place before torch loads), eager and compiled (`agent.compile`; the first compiled call, the
compile, is not counted); the settings alternate over `--rounds` rounds and the median of each
is reported side by side.

    python benchmarks/reproducible.py --json   # {"cost_eager": 0.04, "cost_compiled": ...}
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def child(reproducible: bool, path: str, hidden: int, batch: int, calls: int) -> dict:
    """Runs in its own process: updates/s of `path` ('eager' or 'compiled')."""
    sys.path.insert(0, ROOT)
    import ml_collections

    from srlvic.core import numerics

    agent = ml_collections.ConfigDict({"reproducible": reproducible, "torch_threads": 1})
    in_effect = numerics.prepare(agent) if reproducible else False
    import torch

    torch.set_num_threads(1)
    from benchmarks.learner_update import _ours, make_batch

    sac, risk = _ours(hidden, True, 0 if path == "compiled" else None)
    data = make_batch(batch, 0)
    t0 = time.perf_counter()
    sac(data)
    risk(data)  # the compile, on the compiled path
    first = time.perf_counter() - t0
    for _ in range(5):
        sac(data)
        risk(data)
    t0 = time.perf_counter()
    for _ in range(calls):
        sac(data)
        risk(data)
    rate = calls / (time.perf_counter() - t0)
    return {"updates_per_s": rate, "first_call_s": first, "in_effect": in_effect,
            "capability": torch.backends.cpu.get_cpu_capability()}


def run_child(reproducible: bool, path: str, args) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--child", path, "--hidden",
           str(args.hidden), "--batch", str(args.batch), "--calls", str(args.calls)]
    if reproducible:
        cmd.append("--reproducible")
    env = {k: v for k, v in os.environ.items()
           if k not in ("ATEN_CPU_CAPABILITY", "MKL_CBWR", "TORCHINDUCTOR_CPP_MARCH")}
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env, cwd=ROOT)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hidden", type=int, default=64)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--calls", type=int, default=300)
    p.add_argument("--rounds", type=int, default=3, help="eager rounds (off, on alternating)")
    p.add_argument("--compiled_rounds", type=int, default=1)
    p.add_argument("--json", action="store_true")
    p.add_argument("--child", choices=("eager", "compiled"), help=argparse.SUPPRESS)
    p.add_argument("--reproducible", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print(json.dumps(child(args.reproducible, args.child, args.hidden, args.batch,
                               args.calls)))
        return
    result: dict = {"hidden": args.hidden, "batch": args.batch, "calls": args.calls}
    for path, rounds in (("eager", args.rounds), ("compiled", args.compiled_rounds)):
        if rounds < 1:
            continue
        runs = {False: [], True: []}
        for _ in range(rounds):
            for setting in (False, True):
                runs[setting].append(run_child(setting, path, args))
        off = statistics.median(r["updates_per_s"] for r in runs[False])
        on = statistics.median(r["updates_per_s"] for r in runs[True])
        result.update({
            f"updates_per_s_{path}": off, f"updates_per_s_{path}_reproducible": on,
            f"cost_{path}": 1.0 - on / off,
            f"first_call_s_{path}": statistics.median(r["first_call_s"] for r in runs[False]),
            f"first_call_s_{path}_reproducible": statistics.median(
                r["first_call_s"] for r in runs[True]),
            f"capability_{path}": runs[False][0]["capability"],
            f"capability_{path}_reproducible": runs[True][0]["capability"],
        })
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:40s} {v:.3f}" if isinstance(v, float) else f"{k:40s} {v}")


if __name__ == "__main__":
    main()
