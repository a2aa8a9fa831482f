"""The console view of trials: one progress bar per running trial, reset at every stage so each
stage has its own unit, rate and ETA, a line per stage, and the one summary line a trial ends with.
Nothing here changes a record.

The stages of a trial, in order (D-UX-1): offline data (scripted moves), pre-training (updates),
training (environment steps, the step budget's unit, with episodes, successes and violations
beside it), the final test (episodes) and the safety-critic probe (actions). A one-off
`torch.compile` of an update gets a line before it starts and one when it is done; the step
budget that ends training gets a line. A queued trial of a pool has no bar until it starts.
"""

from __future__ import annotations

import csv
import json
import os
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

import ml_collections

from analysis.clihelp import plain
from analysis.trialtime import trial_time
from srlvic.run.cli import last_line

# What one torch.compile of an update costs on a 2-core machine (D-UX-2: 60-100 s alone, about
# 200 s while other work shares the cores; the line after it gives the measured time).
COMPILE_ESTIMATE_S = 120
def format_duration(seconds: float) -> str:
    """Rounded for people: '42 s', '3 min 05 s', '2 h 07 min'."""
    s = int(round(float(seconds)))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def time_text(done: Mapping[str, Any]) -> str | None:
    """The trial's time (analysis.trialtime, D-UX-4) for people: '1 h 05 min (offline 4 min 10 s,
    training 48 min 02 s, final test 12 min 40 s)'."""
    t = trial_time(done)
    if t["total"] is None:
        return None
    parts = [f"{name} {format_duration(t[key])}" for name, key in
             (("offline", "offline"), ("training", "training"), ("final test", "final_test"))
             if t[key] is not None]
    return format_duration(t["total"]) + (f" ({', '.join(parts)})" if parts else "")


class Slots:
    """The screen lines of a pool's bars: a starting trial takes the lowest free one."""

    def __init__(self) -> None:
        self.used: set[int] = set()

    def take(self) -> int:
        slot = min(set(range(len(self.used) + 1)) - self.used)
        self.used.add(slot)
        return slot

    def give(self, slot: int) -> None:
        self.used.discard(slot)


def queued_line(trials, workers: int) -> str | None:
    """The pool's plan: which trials start now and which wait (they get a bar when they start)."""
    names = [f"{cfg.name} seed {cfg.seed}" for cfg, _ in trials]
    if len(names) <= workers:
        return None
    return (f"{len(names)} trials on {workers} workers: {', '.join(names[:workers])} start now; "
            f"queued: {', '.join(names[workers:])}")


class TrialView:
    """The console view of one trial: one bar, reset per stage, and one line per stage event.
    The bar is made at the trial's first event, so a queued trial shows nothing and ticks not."""

    def __init__(self, config: ml_collections.ConfigDict, position: int, enabled: bool,
                 slots: Slots | None = None):
        self.enabled = enabled
        self.label = f"[{config.name}] seed {config.seed}"
        self.desc = f"{config.name} s{config.seed}"
        self.horizon = int(config.task.horizon)
        self.position, self.slots = position, slots
        self.bar = None
        self.episodes = int(config.protocol.episodes)
        self.compile_start: float | None = None

    def line(self, text: str) -> None:
        if self.enabled:
            from tqdm import tqdm

            tqdm.write(f"{self.label}: {plain(text)}", file=sys.stderr)

    def _stage_bar(self, what: str, total: int, unit: str, initial: int = 0) -> None:
        """A new stage: the bar restarts with its own total, unit, rate and ETA."""
        if not self.enabled:
            return
        from tqdm import tqdm

        if self.bar is None:
            if self.slots is not None:
                self.position = self.slots.take()
            self.bar = tqdm(total=total, position=self.position, dynamic_ncols=True,
                            leave=self.slots is None, unit=unit, mininterval=1.0)
        self.bar.unit = unit
        self.bar.set_description_str(f"{self.desc} {what}", refresh=False)
        self.bar.set_postfix_str("", refresh=False)
        self.bar.reset(total=total)
        if initial:
            self.bar.n = initial
            self.bar.refresh()

    def _advance(self, done: int, postfix: str = "") -> None:
        if self.bar is not None:
            self.bar.n = min(int(done), self.bar.total or int(done))
            self.bar.set_postfix_str(postfix, refresh=False)
            self.bar.refresh()

    def episode(self, counters: Mapping[str, Any]) -> None:
        """After each training episode: steps done, then episodes, successes and violations."""
        self._advance(int(counters.get("global_steps", 0)),
                      f"ep {counters.get('episodes', '?')}/{self.episodes} "
                      f"succ {counters.get('successes', '?')} viol "
                      f"{counters.get('violations', '?')}")

    def stage(self, name: str, info: Mapping[str, Any]) -> None:
        handler = getattr(self, f"_on_{name}", None)
        if handler is not None:
            handler(info)

    def _on_warning(self, info) -> None:  # shown with or without --progress
        from tqdm import tqdm

        tqdm.write(f"warning: {self.label}: {plain(info['message'])}", file=sys.stderr)

    def _on_offline(self, info) -> None:
        if info["cached"]:
            self.line(f"offline data: loading the cached dataset {info['path']}")
        else:
            self.line(f"offline data: collecting {info['transitions']} scripted moves "
                      f"(cached in {info['path']} for later trials)")
            self._stage_bar("offline data", int(info["transitions"]), "move")

    def _on_collect(self, info) -> None:
        self._advance(int(info["done"]))

    def _on_pretrain(self, info) -> None:
        if int(info["done"]) == 0:
            self.line(f"pre-training the safety critic and the recovery policy: {info['total']} "
                      "updates")
            self._stage_bar("pre-training", int(info["total"]), "upd")
        else:
            self._advance(int(info["done"]))

    def _on_offline_done(self, info) -> None:
        self.line(f"offline stage done in {format_duration(info['seconds'])}: "
                  f"{info['transitions']} moves, {info['violations']} violations, "
                  f"{info['pretrain_updates']} pre-training updates")

    def _on_compile(self, info) -> None:
        self.compile_start = time.perf_counter()
        self.line(f"compiling the {info['update']} update, about {COMPILE_ESTIMATE_S} s "
                  "(torch.compile, once per process; the bar waits meanwhile)")

    def _on_compile_done(self, info) -> None:
        self.line(f"compiled the {info['update']} update in {format_duration(info['seconds'])}")

    def _on_train(self, info) -> None:
        budget, episodes = int(info.get("step_budget", 0)), int(info["episodes"])
        total = budget if budget > 0 else episodes * self.horizon
        limit = (f"{episodes} episodes or {budget} environment steps, whichever comes first"
                 if budget > 0 else f"{episodes} episodes of at most {self.horizon} steps")
        if info["episode"]:
            self.line(f"training resumes at episode {info['episode']}, step "
                      f"{info.get('global_step', 0)} ({limit})")
        else:
            self.line(f"training: {limit}")
        self._stage_bar("training", total, "step", int(info.get("global_step", 0)))

    def _on_budget(self, info) -> None:
        self.line(f"step budget reached: {info['steps']} environment steps after "
                  f"{info['episodes']} episodes; training ends here")

    def _on_final_test(self, info) -> None:
        if info["episodes"]:
            self.line(f"final test: {info['episodes']} deterministic episodes")
            self._stage_bar("final test", int(info["episodes"]), "ep")

    def _on_final_test_stochastic(self, info) -> None:
        if info["episodes"]:
            self.line(f"final test: {info['episodes']} episodes of the sampled (training) "
                      "policies, same starts")
            self._stage_bar("final test, sampled", int(info["episodes"]), "ep")

    def _on_final_test_episode(self, info) -> None:
        self._advance(int(info["done"]), f"succ {info['successes']} viol {info['violations']}")

    def _on_probe(self, info) -> None:
        self.line(f"safety-critic probe: {info['actions']} single actions")
        self._stage_bar("probe", int(info["actions"]), "act")

    def _on_probe_step(self, info) -> None:
        self._advance(int(info["done"]))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
            if self.slots is not None:
                self.slots.give(self.position)


def summary_line(result: dict[str, Any] | BaseException, path: str) -> str:
    """The last word on one trial: its directory, successes, violations, the final test and the
    trial's time with its parts (`analysis.trialtime`)."""
    if isinstance(result, BaseException):
        return f"FAILED in {path}: {type(result).__name__}: {plain(last_line(str(result)))}"
    parts = [f"done in {result.get('trial_dir', path)}"]
    if "episodes" in result:
        parts.append(f"{result['episodes']} episodes, {result.get('successes', '?')} successes, "
                     f"{result.get('violations', '?')} violations")
    test = result.get("final_test")
    if isinstance(test, Mapping) and test.get("episodes"):
        parts.append(f"final test {test['successes']}/{test['episodes']} successes, "
                     f"{test['violations']} violations")
    text = time_text(result)
    if text is not None:
        parts.append(f"time {text}")
    return "; ".join(parts)


def _done_summary(path: str) -> dict[str, Any] | None:
    try:
        with open(os.path.join(path, "DONE")) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


LAST = 50  # the last-episodes window of the summary (the findings' late success, D-STUDY-5)
WIDTHS = (8, 5, 5, 11, 12, 9, 9)  # the summary's columns after the experiment and the seed


def _late_success(path: str, last: int = LAST) -> float | None:
    """Success rate over the trial's last `last` training episodes (episodes.csv), None without."""
    try:
        with open(os.path.join(path, "episodes.csv"), newline="") as f:
            rows = list(csv.DictReader(f))[-last:]
        return sum(int(r["success"]) for r in rows) / len(rows) if rows else None
    except (OSError, ValueError, KeyError, csv.Error):  # missing or unreadable: no figure
        return None


def summary_table(trials: Sequence[tuple[ml_collections.ConfigDict, str, str]]) -> str:
    """One line per finished trial (its seed, episodes, cumulative S and V, (S+1)/(V+1), success
    over the last 50 episodes, final test) and, for an experiment of several seeds or of none
    finished, its total: finished / all seeds, the sums, the late success averaged over seeds
    ('-' where no seed has finished)."""
    rows: dict[str, list[tuple[int, dict[str, Any], float | None]]] = {}
    for cfg, path, _ in trials:
        done = _done_summary(path)
        rows.setdefault(cfg.name, []).append(
            (int(cfg.seed), done or {}, _late_success(path) if done else None))
    n = max([30, *map(len, rows)])  # the name column fits every name
    head = (f"{'experiment':<{n}} {'seed':>5} {'episodes':>8} {'succ':>5} {'viol':>5} "
            f"{'(S+1)/(V+1)':>11} {f'succ last {LAST}':>12} {'test succ':>9} {'test viol':>9}")
    lines = [head, "-" * len(head)]

    def line(name, seed, done, late):
        if not done.get("episodes"):  # nothing finished: no figures
            return f"{name:<{n}} {seed:>5} " + " ".join(f"{'-':>{w}}" for w in WIDTHS)
        s, v = int(done.get("successes", 0)), int(done.get("violations", 0))
        test = done.get("final_test") or {}
        late_text = "-" if late is None else f"{late:.2f}"
        test_text = f"{test.get('successes', 0)}/{test.get('episodes', 0)}"
        return (f"{name:<{n}} {seed:>5} {done.get('episodes', 0):>8} {s:>5} {v:>5} "
                f"{(s + 1) / (v + 1):>11.3f} {late_text:>12} {test_text:>9} "
                f"{test.get('violations', 0):>9}")

    for name, seeds in rows.items():
        fin = [(seed, d, late) for seed, d, late in seeds if d]
        lines += [line(name, seed, d, late) for seed, d, late in fin]
        if len(seeds) > 1 or not fin:
            total = {k: sum(int(d.get(k, 0)) for _, d, _ in fin)
                     for k in ("episodes", "successes", "violations")}
            total["final_test"] = {k: sum(int((d.get("final_test") or {}).get(k, 0))
                                          for _, d, _ in fin)
                                   for k in ("episodes", "successes", "violations")}
            lates = [late for _, _, late in fin if late is not None]
            lines.append(line(name, f"{len(fin)}/{len(seeds)}", total,
                              sum(lates) / len(lates) if lates else None))
    return "\n".join(lines)
