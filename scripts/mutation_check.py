"""Deliberate algorithm bugs that the test suite must catch (D-TEST-1).

    python scripts/mutation_check.py [--only=NAME]

Each mutation edits one line of a copy of the source tree (the working tree is never touched),
runs the tests that guard it in that copy, and must make them fail. The unmutated copy must pass
the same tests first. Prints one line per mutation and exits 1 if any mutation survives.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]
COPIED = ("srlvic", "tasks", "experiments", "analysis", "tests", "pyproject.toml")
GUARDS = "tests/srlvic/test_algorithm_guards.py"


class Mutation(NamedTuple):
    name: str
    path: str
    old: str
    new: str
    tests: str
    breaks: str


MUTATIONS = (
    Mutation(
        "relabelling-swap", "srlvic/core/trainer.py",
        "state.task_buffer.push(t.obs, t.a_task, t.reward, t.next_obs, t.mask)\n"
        "    if state.constraint_buffer is not None:\n"
        "        state.constraint_buffer.push(t.obs, t.a_exec, t.cost, t.next_obs, t.mask)",
        "state.task_buffer.push(t.obs, t.a_exec, t.reward, t.next_obs, t.mask)\n"
        "    if state.constraint_buffer is not None:\n"
        "        state.constraint_buffer.push(t.obs, t.a_task, t.cost, t.next_obs, t.mask)",
        GUARDS, "Recovery RL's action relabelling (B-RRL)",
    ),
    Mutation(
        "truncation-terminal", "srlvic/core/rollout.py",
        "0.0 if terminated else 1.0", "0.0 if terminated or truncated else 1.0",
        GUARDS, "the S16 mask (a horizon cut is not terminal)",
    ),
    Mutation(
        "risk-target-no-mask", "srlvic/agents/safety_critic.py",
        "return cost + mask * self.gamma_risk * next_risk",
        "return cost + self.gamma_risk * next_risk",
        "tests/srlvic/agents/test_safety_critic.py", "the S16 mask in the Q_risk target",
    ),
    Mutation(
        "sac-target-no-mask", "srlvic/agents/sac.py",
        "return rew + mask * gamma * (next_q - alpha * next_log_prob)",
        "return rew + gamma * (next_q - alpha * next_log_prob)",
        "tests/srlvic/agents/test_sac.py", "the S19 mask in the SAC critic target",
    ),
    Mutation(
        "compiled-adam-betas", "srlvic/agents/gradient.py",
        'beta1, beta2 = group["betas"]', 'beta2, beta1 = group["betas"]',
        "tests/srlvic/agents/test_compiled.py", "the compiled path's Adam (D-PERF-3)",
    ),
    Mutation(
        "crossq-target-not-held", "srlvic/agents/sac.py",
        "q, next_q = q_all[:, :n], q_all[:, n:].detach()", "q, next_q = q_all[:, :n], q_all[:, n:]",
        "tests/srlvic/agents/test_crossq.py", "CrossQ's target held constant (D-LEARN-12)",
    ),
    Mutation(
        "policy-delay-ignored", "srlvic/agents/sac.py",
        "self.updates % self.policy_delay == 0, subset)", "True, subset)",
        "tests/srlvic/agents/test_crossq.py", "the actor's delay (D-LEARN-12)",
    ),
    Mutation(
        "redq-target-all-heads", "srlvic/agents/sac.py",
        "next_q = next_q.index_select(0, subset)", "next_q = next_q",
        "tests/srlvic/agents/test_ensemble.py", "REDQ's target over a random subset (D-LEARN-13)",
    ),
    Mutation(
        "redq-actor-min", "srlvic/agents/sac.py",
        'self.actor_reduce = "min" if self.target_heads == self.heads else "mean"',
        'self.actor_reduce = "min"',
        "tests/srlvic/agents/test_ensemble.py", "REDQ's actor on the heads' mean (D-LEARN-13)",
    ),
)


def _copy_tree(dst: Path) -> None:
    for name in COPIED:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dst / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy2(src, dst / name)


def _tests_pass(tree: Path, tests: str) -> bool:
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", tests]
    proc = subprocess.run(cmd, cwd=tree, capture_output=True, text=True)
    return proc.returncode == 0


def check(mutation: Mutation) -> str:
    """'caught' | 'survived' | a problem with the check itself."""
    with tempfile.TemporaryDirectory(prefix="srlvic-mutation-") as tmp:
        tree = Path(tmp)
        _copy_tree(tree)
        if not _tests_pass(tree, mutation.tests):
            return "invalid: the guard tests fail without the mutation"
        target = tree / mutation.path
        text = target.read_text()
        if mutation.old not in text:
            return f"invalid: the line to mutate is no longer in {mutation.path}"
        target.write_text(text.replace(mutation.old, mutation.new))
        return "survived" if _tests_pass(tree, mutation.tests) else "caught"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=[m.name for m in MUTATIONS], default=None)
    args = parser.parse_args(argv)
    chosen = [m for m in MUTATIONS if args.only in (None, m.name)]
    bad = 0
    for m in chosen:
        verdict = check(m)
        bad += verdict != "caught"
        print(f"{m.name:22s} {verdict:9s} breaks {m.breaks}; guarded by {m.tests}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
