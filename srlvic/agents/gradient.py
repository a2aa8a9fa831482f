"""One gradient step of a learner's loss, the same for every learner and both paths (D-PERF-1,
D-PERF-3).

Each update is written once, as functions of the learner's state: its losses are pure functions of
the network (at its parameters), the batch and the sampling noise, returning (loss, aux), and
`step(opt, loss_fn, net)` minimises one of them by one Adam step of the network's parameters. The
update runs eager (`agent.compile = False`, and the first `agent.compile_after` updates) or as one
`torch.compile` graph (`compiled_function`); what `step` does then depends only on what the update
was handed as its optimiser:

- eager: the `torch.optim.Adam` itself; autograd `backward()` and `Adam.step()`.
- in the graph: `adam_state(opt)`, the same optimiser's state tensors and hyper-parameters;
  gradients from `torch.func.grad_and_value` and Adam's arithmetic from torch's functional form
  (`torch.optim.adam.adam`) on that state, so that forward, backward, Adam and Polyak are one graph
  that inductor turns into fused C++ loops around the matrix multiplies. `Adam.step()` cannot be
  in that graph: it breaks the graph on purpose and guards on its own state tensors (D-PERF-3).

Sampling noise is drawn outside the update from the learners' generators in the same order on both
paths, so both see the same noise and one seed still determines a run. The state (`state_dict`)
is the same on both paths.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import torch
from torch import Tensor, nn
from torch.optim.adam import adam as adam_arithmetic


class AdamState(NamedTuple):
    """What one Adam step needs from a `torch.optim.Adam` (single group): its state tensors and
    hyper-parameters. The graph gets these, never the optimiser object, because dynamo guards an
    optimiser by identity and would recompile for every new learner (every trial of a worker)."""

    exp_avgs: list[Tensor]
    exp_avg_sqs: list[Tensor]
    steps: list[Tensor]
    lr: float
    beta1: float
    beta2: float
    eps: float
    weight_decay: float


Optimiser = torch.optim.Adam | AdamState  # eager | inside the compiled graph


def adam(params, lr: float, beta1: float = 0.9) -> torch.optim.Adam:
    """Every learner's optimiser: Adam (beta2 0.999), with torch's fused CPU kernel where the build
    has it."""
    betas = (beta1, 0.999)
    try:
        return torch.optim.Adam(params, lr=lr, betas=betas, fused=True)
    except (RuntimeError, TypeError):  # a torch build without the fused CPU kernel
        return torch.optim.Adam(params, lr=lr, betas=betas)


def step(opt: Optimiser, loss_fn: Callable, net: nn.Module | Tensor) -> tuple[Tensor, Any]:
    """Minimise `loss_fn(net) -> (loss, aux)` by one Adam step of the parameters of `net` (a
    module, or one parameter tensor such as log_alpha); returns the detached loss and aux.

    Eager `loss_fn` gets `net` itself; in the graph it gets `net` as a function of the parameters
    that torch.func differentiates (`torch.func.functional_call`: no `.grad` fields, no autograd
    engine call, so it compiles). The same loss code serves both."""
    if isinstance(opt, torch.optim.Optimizer):
        loss, aux = loss_fn(net)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return loss.detach(), aux
    if isinstance(net, nn.Module):
        params = dict(net.named_parameters())

        def loss_of(p):
            return loss_fn(lambda *inputs: torch.func.functional_call(net, p, inputs))
    else:
        params, loss_of = {"": net}, lambda p: loss_fn(p[""])
    grads, (loss, aux) = torch.func.grad_and_value(loss_of, has_aux=True)(params)
    _adam_step(list(params.values()), list(grads.values()), opt)
    return loss.detach(), aux


@torch.no_grad()
def _adam_step(params: list[Tensor], grads: list[Tensor], state: AdamState) -> None:
    """torch's single-tensor Adam arithmetic on the optimiser's state, which inductor fuses."""
    adam_arithmetic(
        params,
        grads,
        state.exp_avgs,
        state.exp_avg_sqs,
        [],
        state.steps,
        foreach=False,
        fused=False,
        amsgrad=False,
        beta1=state.beta1,
        beta2=state.beta2,
        lr=state.lr,
        weight_decay=state.weight_decay,
        eps=state.eps,
        maximize=False,
    )


def use_compiled(compile_after: int | None, opt: torch.optim.Optimizer) -> bool:
    """Whether this update runs compiled: `compile_after` is None (eager always) or the number of
    updates a learner runs eager first, counted by Adam's own step (`opt`'s first parameter), so
    the switch lands on the same update in a resumed run as in an uninterrupted one."""
    if compile_after is None:
        return False
    state = opt.state.get(opt.param_groups[0]["params"][0])
    return (int(state["step"]) if state else 0) >= compile_after


def adam_state(opt: torch.optim.Adam | None) -> AdamState | None:
    """`opt`'s state for the graph, created first where missing, in the format `torch.optim.Adam`
    itself creates lazily, so `state_dict()` is the same in both paths."""
    if opt is None:
        return None
    (group,) = opt.param_groups
    for p in group["params"]:
        state = opt.state[p]
        if not state:
            state["step"] = torch.zeros((), dtype=torch.float32, device=p.device)
            state["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
            state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
    states = [opt.state[p] for p in group["params"]]
    beta1, beta2 = group["betas"]
    return AdamState(
        [s["exp_avg"] for s in states],
        [s["exp_avg_sq"] for s in states],
        [s["step"] for s in states],
        float(group["lr"]),
        float(beta1),
        float(beta2),
        float(group["eps"]),
        float(group["weight_decay"]),
    )


# D-PERF-4: inductor writes the graph's wrapper (the code that calls its ~50 fused kernels and
# ~95 matrix multiplies) in C++ instead of Python. The kernels are the same, so the learner state
# is bit-identical; at width 64, where a call is mostly overhead, an update ran 1.03-1.32x faster.
COMPILE_OPTIONS = {"cpp_wrapper": True}


@functools.cache
def _compiled_with(fn: Callable, options: tuple) -> Callable:
    """`torch.compile` as every learner uses it: inductor with these options, one graph (a graph
    break is an error, not a silent slowdown), static shapes (the batch size is fixed for a
    run)."""
    return torch.compile(fn, backend="inductor", fullgraph=True, dynamic=False,
                         options=dict(options))


def compiled_function(fn: Callable) -> Callable:
    """One compiled wrapper per update function and options for the whole process (all learners
    share it)."""
    return _compiled_with(fn, tuple(sorted(COMPILE_OPTIONS.items())))


@contextlib.contextmanager
def compile_options(**options):
    """Compile (and run) the updates inside with these inductor options instead of
    `COMPILE_OPTIONS`; the benchmark's side-by-side path without the C++ wrapper (D-PERF-4)."""
    global COMPILE_OPTIONS
    saved, COMPILE_OPTIONS = COMPILE_OPTIONS, {**COMPILE_OPTIONS, **options}
    try:
        yield
    finally:
        COMPILE_OPTIONS = saved
