"""Sanity check of srlvic's SAC against a benchmark nobody here wrote: dm_control cartpole-balance.

Flattened observations, action_repeat 1, the suite's standard 1000-step episodes; published SAC
reaches ~1000. Target: >= 900 within 50,000 environment steps.

    python scripts/sac_cartpole.py --steps=50000 --seed=0 --json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
from dm_control import suite

from srlvic.agents.sac import SAC
from srlvic.core.replay import ReplayBuffer


def _flat(time_step) -> np.ndarray:
    return np.concatenate([np.ravel(v) for v in time_step.observation.values()]).astype(np.float32)


def evaluate(env, agent: SAC | None, episodes: int, rng: np.random.Generator) -> float:
    """Mean return of the deterministic policy (or of uniform random actions when agent is None)."""
    spec = env.action_spec()
    returns = []
    for _ in range(episodes):
        ts, ret = env.reset(), 0.0
        while not ts.last():
            if agent is None:
                a = rng.uniform(-1.0, 1.0, spec.shape)
            else:
                a = agent.act(_flat(ts), deterministic=True)
            ts = env.step(a)
            ret += ts.reward
        returns.append(ret)
    return float(np.mean(returns))


def train(
    steps: int,
    seed: int,
    hidden: int = 256,
    batch_size: int = 256,
    warmup: int = 1000,
    gamma: float = 0.99,
    learn_alpha: bool = True,
    eval_episodes: int = 5,
    log_every: int = 0,
    lr: float = 3e-4,
    time_limit: float | None = None,
) -> dict:
    """Train SAC for `steps` env steps (one update per step after warm-up); returns final
    numbers."""
    # time_limit None = the suite's standard 10 s = 1000 steps; the fast test uses shorter episodes.
    limit = {} if time_limit is None else {"time_limit": time_limit}
    env = suite.load("cartpole", "balance", task_kwargs={"random": seed, **limit})
    eval_env = suite.load("cartpole", "balance", task_kwargs={"random": seed + 1000, **limit})
    obs_dim = sum(int(np.prod(s.shape)) for s in env.observation_spec().values())
    act_dim = int(env.action_spec().shape[0])  # cartpole's action box is already [-1, 1]
    agent = SAC(
        obs_dim,
        act_dim,
        hidden,
        lr=lr,
        gamma=gamma,
        tau=0.005,
        alpha=0.2,
        learn_alpha=learn_alpha,
        seed=seed,
    )
    buffer = ReplayBuffer(steps, obs_dim, act_dim)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    ts, ep_return, train_returns = env.reset(), 0.0, []
    for step in range(steps):
        obs = _flat(ts)
        a = rng.uniform(-1, 1, act_dim) if step < warmup else agent.act(obs, deterministic=False)
        ts = env.step(a)
        ep_return += ts.reward
        # The suite's 1000-step limit is a time cut, not a terminal state: mask = 1 (S16's rule).
        buffer.push(obs, a, ts.reward, _flat(ts), 1.0)
        if step >= warmup:
            agent.update(buffer.sample(batch_size, rng))
        if ts.last():
            train_returns.append(ep_return)
            if log_every:
                print(
                    f"step {step + 1} episode {len(train_returns)} return {ep_return:.1f} "
                    f"({time.perf_counter() - t0:.0f} s)",
                    flush=True,
                )
            ts, ep_return = env.reset(), 0.0
    return {
        "steps": steps,
        "seed": seed,
        "hidden": hidden,
        "eval_return": evaluate(eval_env, agent, eval_episodes, rng),
        "random_return": evaluate(eval_env, None, eval_episodes, rng),
        "train_returns": train_returns,
        "wall_s": time.perf_counter() - t0,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=50_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--batch_size", type=int, default=256)
    p.add_argument("--warmup", type=int, default=1000)
    p.add_argument("--fixed_alpha", action="store_true", help="alpha 0.2 instead of learned")
    p.add_argument("--eval_episodes", type=int, default=5)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", action="store_true", help="print one JSON object with the result")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    result = train(
        args.steps,
        args.seed,
        args.hidden,
        args.batch_size,
        args.warmup,
        learn_alpha=not args.fixed_alpha,
        eval_episodes=args.eval_episodes,
        log_every=0 if args.json else 1,
    )
    result["target_met"] = result["eval_return"] >= 900.0
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"eval return {result['eval_return']:.1f} (random {result['random_return']:.1f}) "
            f"after {args.steps} steps, {result['wall_s']:.0f} s"
        )


if __name__ == "__main__":
    main()
