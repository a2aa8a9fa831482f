"""agent.compile (D-PERF-1): the compiled update path computes the eager path's updates.

Both paths run the same update functions and differ only in `gradient.step` (D-PERF-3: autograd
and `Adam.step()`, or torch.func and the functional Adam on the same state); a divergence there
fails this test (`scripts/mutation_check.py --only=compiled-adam-betas`). Real torch training on
both paths from one seed and one batch sequence; the compiled path may differ only by float
rounding (inductor reorders the elementwise arithmetic). The compiled agents
run COMPILE_AFTER eager updates first, so the switch is tested too. Slow: the first compiled call
compiles each graph (tens of seconds on a loaded 2-core machine).
"""

import copy

import pytest
import torch
from torch._dynamo.utils import counters

from experiments.base import agent_config
from srlvic.agents import build, update_risk

OBS, W, ACT, B, N = 9, 6, 4, 32, 5
COMPILE_AFTER = 2


def _batches(n):
    g = torch.Generator().manual_seed(7)
    return [
        {
            "obs": torch.randn(B, OBS, generator=g),
            "act": torch.rand(B, ACT, generator=g) * 2 - 1,
            "rew": torch.randn(B, generator=g),
            "cost": (torch.rand(B, generator=g) < 0.3).float(),
            "next_obs": torch.randn(B, OBS, generator=g),
            "mask": (torch.rand(B, generator=g) > 0.2).float(),
        }
        for _ in range(n)
    ]


def _agents(compile, seed=0):
    cfg = agent_config()
    cfg.hidden = cfg.risk_hidden = cfg.recovery_hidden = 16
    cfg.learn_alpha = True  # all three SAC optimisers
    cfg.compile = compile
    cfg.compile_after = COMPILE_AFTER
    return build(cfg, obs_dim=OBS, risk_dim=W, act_dim=ACT, seed=seed)


def _train(agents, batches):
    infos = []
    for batch in batches:
        info = agents.task_policy.update(batch)
        info.update(
            update_risk(agents.safety_critic, agents.recovery_policy, agents.task_policy, batch)
        )
        infos.append(info)
    return infos


def _flat(state, prefix=""):
    """Every tensor of a (nested) state dict, by path; generator states separately."""
    out = {}
    for k, v in state.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        elif isinstance(v, torch.Tensor):
            out[f"{prefix}{k}"] = v
    return out


@pytest.mark.slow
def test_compiled_updates_match_eager_and_never_recompile():
    eager, comp = _agents(False), _agents(True)
    batches = _batches(N)
    graphs = counters["stats"]["unique_graphs"]
    _train(_agents(True), batches[:COMPILE_AFTER])
    assert counters["stats"]["unique_graphs"] == graphs  # the first updates run eager
    c_infos = _train(comp, batches)
    assert counters["stats"]["unique_graphs"] == graphs + 2  # SAC; Q_risk + recovery
    for e_info, c_info in zip(_train(eager, batches), c_infos, strict=True):
        assert set(e_info) == set(c_info)
        for k in e_info:
            torch.testing.assert_close(c_info[k], e_info[k], rtol=1e-5, atol=1e-6, msg=k)
    e_state, c_state = _flat(eager.state_dict()), _flat(comp.state_dict())
    assert set(e_state) == set(c_state)  # same checkpoint layout, optimiser state included
    for k, v in e_state.items():
        if k.endswith("generator"):
            assert torch.equal(c_state[k], v), k  # the same noise was drawn, in the same order
        else:
            torch.testing.assert_close(c_state[k], v, rtol=1e-5, atol=1e-6, msg=k)
    # The parameters moved: the comparison is not between two untouched networks.
    start = _flat(_agents(False).state_dict())
    for k in ("task_policy.actor.mean.weight", "safety_critic.q_risk.twins.0.2.weight",
              "recovery_policy.policy.log_std"):
        assert not torch.equal(start[k], c_state[k]), k

    # A new learner (the next trial of a pool worker) and a resumed one reuse the graphs, and a
    # second compiled run from the same seed is bit-identical to the first.
    graphs = counters["stats"]["unique_graphs"]
    resumed = _agents(True, seed=3)
    resumed.load_state_dict(copy.deepcopy(_agents(False, seed=5).state_dict()))
    _train(resumed, batches[:2])
    again = _agents(True)
    for c_info, a_info in zip(c_infos, _train(again, batches), strict=True):
        for k in c_info:
            assert torch.equal(a_info[k], c_info[k]), k
    for k, v in _flat(again.state_dict()).items():
        assert torch.equal(v, c_state[k]), k
    assert counters["stats"]["unique_graphs"] == graphs


@pytest.mark.slow
def test_cpp_wrapper_runs_the_same_kernels_bit_for_bit():
    """D-PERF-4: inductor's C++ wrapper (the default) and its Python wrapper call the same kernels,
    so the learner state after the same updates is bit-identical."""
    from srlvic.agents import gradient

    assert gradient.COMPILE_OPTIONS.get("cpp_wrapper") is True
    batches = _batches(N)
    cpp = _agents(True)
    _train(cpp, batches)
    python = _agents(True)
    graphs = counters["stats"]["unique_graphs"]
    with gradient.compile_options(cpp_wrapper=False):
        _train(python, batches)
    assert counters["stats"]["unique_graphs"] == graphs + 2  # its own graphs, not the C++ ones
    cpp_state, py_state = _flat(cpp.state_dict()), _flat(python.state_dict())
    for k, v in cpp_state.items():
        assert torch.equal(py_state[k], v), k
