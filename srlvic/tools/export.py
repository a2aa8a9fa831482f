"""Export of the trained task policy for deployment:
`python -m srlvic.export --run=TRIAL_DIR --out=FILE [--overwrite]`.

Writes a TorchScript module FILE whose `forward(obs)` maps RAW observations (B, 9) or (9,) -- the
environment's units, the scaling of S19 happens inside -- to the deterministic action (tanh of the
actor's mean) in [-1, 1]^4, and whose `physical(obs)` returns the same action de-normalised to
[Kx, Ky, dPx, dPy] in N/m and m (S14; a constant-stiffness experiment, S25, returns its K). The
observation/action contract is written beside it as FILE.json and embedded as the TorchScript extra
file `contract.json`. The safety gate is not part of the export: this is the task policy alone.
An existing FILE or FILE.json (perhaps a record of a trial) is only replaced with --overwrite.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor, nn

from srlvic.core import records
from srlvic.core.obs import ObsScaler
from srlvic.run.cli import LaunchError, refuse_existing, require, run_app, run_tool
from srlvic.run.identity import config_hash, load_trial
from tasks.control import denormalise

CONTRACT_EXTRA_FILE = "contract.json"


class DeterministicPolicy(nn.Module):
    """Raw obs -> scaled obs -> actor mean -> tanh -> normalised action (and its physical units).

    The scale is `ObsScaler.scale` (S19) and `physical` is `tasks.control.denormalise` (S14, S25)
    compiled by TorchScript: the training code's own definitions, not copies."""

    def __init__(self, actor: nn.Module, obs_scale: Tensor, k_min: float, k_max: float,
                 dp_max: float, constant_stiffness: float):
        super().__init__()
        # Only the mean path of the tanh-Gaussian actor (networks.GaussianActor: trunk -> mean).
        self.trunk = actor.trunk
        self.mean = actor.mean
        self.register_buffer("obs_scale", obs_scale.to(torch.float32))
        self.k_min, self.k_max, self.dp_max = float(k_min), float(k_max), float(dp_max)
        self.constant_stiffness = float(constant_stiffness)

    def forward(self, obs: Tensor) -> Tensor:
        return torch.tanh(self.mean(self.trunk(obs.to(torch.float32) / self.obs_scale)))

    @torch.jit.export
    def physical(self, obs: Tensor) -> Tensor:
        k, dp = denormalise(self.forward(obs), self.k_min, self.k_max, self.dp_max,
                            self.constant_stiffness)
        return torch.cat([k, dp], dim=-1)


def contract(config) -> dict[str, Any]:
    """The observation and action contract of the exported policy (S2, S14, S15, S19)."""
    t, a = config.task, config.agent
    return {
        "experiment": config.name,
        "seed": int(config.seed),
        "config_hash": config_hash(config),
        "observation": {
            "shape": [9],
            "names": ["Fx", "Fy", "Fz", "Tx", "Ty", "Tz", "Px", "Py", "Pz"],
            "units": ["N", "N", "N", "Nm", "Nm", "Nm", "m", "m", "m"],
            "frame": "maze frame (origin: entrance centre, +y into the maze); the wrench is the "
                     "contact wrench the environment exerts on the peg, at the F/T sensor site, "
                     "peg weight/inertia excluded (S2); P is the peg tip position",
            "input": "raw, unscaled; the module divides by `scale` itself (S19)",
            "scale": ObsScaler.from_agent(a).scale.tolist(),
        },
        "action": {
            "shape": [4],
            "names": ["Kx", "Ky", "dPx", "dPy"],
            "forward": "normalised action in [-1, 1]^4: tanh of the policy mean (deterministic)",
            "physical": "method physical(obs): [Kx, Ky] in N/m, [dPx, dPy] in m",
            "denormalise": {
                "K": "K = k_min + (a + 1) / 2 * (k_max - k_min)",
                "dP": "dP = a * dp_max",
                "k_min": t.k_min, "k_max": t.k_max, "dp_max": t.dp_max,
                "constant_stiffness": t.constant_stiffness,
                "constant_stiffness_rule":
                    "if > 0: Kx = Ky = constant_stiffness, no projection (S25)",
            },
            "units": ["N/m", "N/m", "m", "m"],
            "frame": "maze frame; dP moves the impedance target x_d = x + [dPx, dPy, 0] (S13)",
            "execution": "one action per action_period s; the controller projects K along dP (S12)",
            "action_period_s": t.action_period,
        },
        "not_included":
            "the safety gate (Q_risk + recovery policy, S18) is not part of this module",
    }


def export_run(run: str, out: str, overwrite: bool = False) -> dict[str, Any]:
    for path in (out, out + ".json"):
        refuse_existing(path, overwrite)

    config, agents = load_trial(run)
    a, t = config.agent, config.task
    scale = torch.as_tensor(ObsScaler.from_agent(a).scale, dtype=torch.float32)
    actor = agents.task_policy.actor
    module = DeterministicPolicy(actor, scale, t.k_min, t.k_max, t.dp_max, t.constant_stiffness)
    module = module.eval().requires_grad_(False)  # an inference artefact
    scripted = torch.jit.script(module)
    meta = contract(config)
    text = json.dumps(meta, indent=2, sort_keys=True)
    records.write_atomic(
        out, lambda f: torch.jit.save(scripted, f, _extra_files={CONTRACT_EXTRA_FILE: text})
    )
    records.write_json_atomic(out + ".json", meta)
    return meta


def _define_flags() -> None:
    from absl import flags

    flags.DEFINE_string("run", None, "Trial directory (DIR/<config.name>/seed_<n>/).")
    flags.DEFINE_string("out", None, "TorchScript file to write (the contract goes to OUT.json).")
    flags.DEFINE_boolean("overwrite", False, "Replace an existing OUT and OUT.json.")
    require("run", "a trial directory")
    require("out", "the TorchScript file to write")


def main(argv: Sequence[str]) -> None:
    from absl import flags

    FLAGS = flags.FLAGS

    def work() -> str:
        if os.path.isdir(FLAGS.out):
            raise LaunchError(f"--out={FLAGS.out}: is a directory (give a file name)")
        export_run(FLAGS.run, FLAGS.out, FLAGS.overwrite)
        return f"{FLAGS.out}: TorchScript task policy; contract in {FLAGS.out}.json"

    run_tool(argv, work)


def run() -> None:
    run_app(_define_flags, main)


if __name__ == "__main__":
    run()
