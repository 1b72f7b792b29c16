"""How many falls can the leg motors save at all? A per-fall trajectory optimiser as a reference.

A policy sees only the exoskeleton's sensors and must act for every fall at once. An *oracle*
knows the fall exactly (direction, strength, arm pose, mass) and searches, for that one fall, an
open-loop command sequence of the eight motors (through the same 30 Hz filter and torque-speed
envelope) that keeps the head off the floor. The share of falls it saves estimates what any leg
controller could reach on this model; a bar below that share is out of reach. It is an estimate
from below: a fall the optimiser does not save may still be savable.

The search is the cross-entropy method (CEM; Rubinstein 1999) over ``knots`` command values per
motor, linearly interpolated over the episode: ``population`` rollouts of the fall in one batched
env per iteration, the ``elites`` best refit a diagonal Gaussian. Iteration 0 includes the
freed (zero) command. Each rollout is scored by a cost that is 0 only for a head-safe fall:
``head_hit`` (Eq. 4.6's event) weighs 10, plus how far the head's centre sank below the head-risk
height c_h (0.3 m, Eq. 4.6) summed over the episode's control steps, in m x s, as a guide toward
safety. The search stops at the first head-safe rollout.

``--objective reward`` asks a different question: does the thesis's reward prefer the falls that
keep the head safe? CEM then maximises each rollout's episode return (the env's reward, Eqs.
4.4-4.7 with the run's weights, summed undiscounted over the episode: what SAC's gamma of 0.99
over 200 steps nearly is; Eq. 4.1's rewriting moves the future terms earlier, it barely changes
their sum), runs every iteration, and reports whether the best-return rollout hit the head, and
the best return among the head-safe rollouts it came across. A best-return rollout that hits the
head where a head-safe one exists means the reward's optimum is not the bar's.

``python -m safefall.reporting.oracle forward --falls 32 --json oracle.json`` (uniform validation
falls of 4.1.2, their own seed, 100 Hz as in training).

Each fall's result keeps the best rollout's knots (``knots``, [K][M] command values) and those of
the highest-return head-safe rollout it saw (``safe_knots``), so the JSON also serves as
demonstrations: ``train.demos=oracle.json`` replays the latter into the replay buffer
(:mod:`safefall.learning.demos`). Draw those falls with a ``--seed`` other than the
validation seed, so that no validation fall is trained on.
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from functools import partial
from typing import Any, Sequence

import numpy as np
import torch
import yaml

from safefall.simulation.falls import FallSpec, FixedFalls
from safefall.simulation.model import ACTUATED_JOINTS, PART_NAMES

HEAD = PART_NAMES.index("head")
HEAD_HIT_COST = 10.0
OBJECTIVES = ("head", "reward")


def knot_commands(knots: np.ndarray, steps: int) -> np.ndarray:
    """[P, K, M] command values at K evenly spaced knots -> [P, steps, M] commands in [-1, 1]."""
    p, k, m = knots.shape
    t = np.linspace(0.0, k - 1, steps)
    lo = np.minimum(np.floor(t).astype(int), k - 2) if k > 1 else np.zeros(steps, dtype=int)
    w = (t - lo)[None, :, None] if k > 1 else np.zeros((1, steps, 1))
    hi = np.minimum(lo + 1, k - 1)
    return np.clip((1 - w) * knots[:, lo] + w * knots[:, hi], -1.0, 1.0)


def rollout_costs(env, commands: np.ndarray, c_h: float = 0.3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run one batch of command sequences [P, T, M] on ``env`` (P copies of one fall); returns each
    rollout's head cost, whether its head touched the floor, and its episode return (the env's
    reward summed over the steps)."""
    from torchrl.envs.utils import step_mdp

    dt = 1.0 / env.base_env.control_hz
    td = env.reset()
    sink = np.zeros(commands.shape[0])
    ret = np.zeros(commands.shape[0])
    for t in range(commands.shape[1]):
        td["action"] = torch.as_tensor(commands[:, t], dtype=torch.float32)
        td = env.step(td)
        nxt = td["next"]  # the env's own outputs: the head's centre height (Eq. 4.6's h) and the reward
        sink += np.maximum(0.0, c_h - nxt["head_height"].reshape(-1).cpu().numpy()) * dt
        ret += nxt["reward"].reshape(-1).cpu().numpy()
        if t < commands.shape[1] - 1:
            td = step_mdp(td)
    hit = td["next", "impacts", "hit"][:, HEAD].cpu().numpy().astype(bool)  # the episode's running record
    return HEAD_HIT_COST * hit + sink, hit, ret


def save_fall(env_cfg: Any, fall: FallSpec, *, population: int = 48, elites: int = 6, iterations: int = 12,
              knots: int = 8, init_std: float = 0.6, smoothing: float = 0.3, seed: int = 0,
              objective: str = "head") -> dict[str, Any]:
    """CEM on one fall. ``objective="head"``: the best rollout's head cost, whether it is head-safe
    (the search stops at the first), its return and the iterations used. ``"reward"``: every
    iteration maximising the return; the best-return rollout's return and head hit, and the best
    return among the head-safe rollouts seen (None if none was). Either way ``knots`` holds the best
    rollout's [K][M] command knots (:func:`knot_commands` turns them into its commands) and
    ``safe_knots`` those of the highest-return head-safe rollout seen (None if none was): the
    demonstration ``train.demos`` replays, the head-safe fall the reward likes best."""
    from safefall.api import fall_env

    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; choose one of {', '.join(OBJECTIVES)}")
    rng = np.random.default_rng(seed)
    env = fall_env(env_cfg, FixedFalls([fall] * population), num_envs=population, control_hz=float(env_cfg.control_hz),
                   seed=seed, record_head_acceleration=False)
    steps = int(round(float(env_cfg.episode_s) * float(env_cfg.control_hz)))
    m = len(ACTUATED_JOINTS)
    mean, std = np.zeros((knots, m)), np.full((knots, m), init_std)
    best = {"cost": np.inf, "head_hit": True, "return": None, "iteration": None, "knots": None}
    safe_return, safe_knots, freed, ran = None, None, None, 0
    try:
        for it in range(iterations):
            ran = it + 1
            samples = mean + std * rng.standard_normal((population, knots, m))
            if it == 0:
                samples[0] = 0.0  # the freed fall is always a candidate
            head_cost, hits, returns = rollout_costs(env, knot_commands(samples, steps))
            costs = head_cost if objective == "head" else -returns
            if it == 0:
                freed = {"cost": float(costs[0]), "head_hit": bool(hits[0]), "return": float(returns[0])}
            if (~hits).any():
                j = int(np.flatnonzero(~hits)[np.argmax(returns[~hits])])
                if safe_return is None or returns[j] > safe_return:
                    safe_return, safe_knots = float(returns[j]), samples[j].tolist()
            k = int(np.argmin(costs))
            if costs[k] < best["cost"]:
                best = {"cost": float(costs[k]), "head_hit": bool(hits[k]), "return": float(returns[k]), "iteration": it,
                        "knots": samples[k].tolist()}
            if objective == "head" and not best["head_hit"]:
                break
            elite = samples[np.argsort(costs)[:elites]]
            mean = (1 - smoothing) * elite.mean(0) + smoothing * mean
            std = (1 - smoothing) * elite.std(0) + smoothing * std
    finally:
        env.close()
    return {"fall": fall.to_dict(), "objective": objective, "saved": not best["head_hit"], "cost": best["cost"],
            "return": best["return"], "best_safe_return": safe_return, "freed_cost": freed["cost"],
            "freed_return": freed["return"], "freed_head_hit": freed["head_hit"], "iterations": ran,
            "best_iteration": best["iteration"], "knots": best["knots"],
            "safe_knots": safe_knots}


def main(argv: Sequence[str] | None = None) -> None:
    from safefall.api import env_config
    from safefall.checkpoint import write_json_atomic
    from safefall.reporting.validation import arms_back, validation_falls
    from safefall.simulation.falls import DIRECTION_CHOICES

    parser = argparse.ArgumentParser(prog="python -m safefall.reporting.oracle", description=__doc__.split("\n\n")[0])
    parser.add_argument("direction", choices=DIRECTION_CHOICES)
    parser.add_argument("--falls", type=int, default=32, help="uniform validation falls of 4.1.2")
    parser.add_argument("--seed", type=int, default=20240,
                        help="their seed; the default is train.validation_seed's, so the falls are the first of "
                             "the validation falls that select and score every checkpoint")
    parser.add_argument("--population", type=int, default=48)
    parser.add_argument("--elites", type=int, default=6)
    parser.add_argument("--iterations", type=int, default=12)
    parser.add_argument("--knots", type=int, default=8)
    parser.add_argument("--objective", choices=OBJECTIVES, default="head",
                        help="head: search for head safety (stops at the first head-safe rollout); "
                             "reward: maximise the env's episode return, every iteration")
    parser.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                        help="an env.* setting, e.g. --env reward.head_contact=2 (repeatable)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads per worker")
    parser.add_argument("--workers", type=int, default=1, help="falls searched at once, one process each")
    parser.add_argument("--json", default=None, help="write every fall's result here")
    args = parser.parse_args(argv)
    for name in ("falls", "population", "iterations", "knots", "workers"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be at least 1")
    if not 1 <= args.elites <= args.population:
        parser.error("--elites must be between 1 and --population")
    torch.set_num_threads(args.threads)
    overrides = {}
    for item in args.env:
        key, sep, value = item.partition("=")
        if not sep or not key:
            parser.error(f"--env takes KEY=VALUE (an env.* key without 'env.'), got {item!r}")
        overrides[key.removeprefix("env.")] = yaml.safe_load(value)
    try:
        cfg = env_config(**overrides)
    except Exception as exc:  # OmegaConf names the unknown key or the bad type
        parser.error(f"--env: {exc}")
    falls = validation_falls(args.direction, cfg.falls, args.falls, args.seed)
    results, t0 = [], time.perf_counter()
    search = partial(_search, cfg, args)
    workers = ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("fork")) if args.workers > 1 else None
    with workers or nullcontext():
        for i, r in enumerate((workers.map if workers else map)(search, range(len(falls)), falls)):  # in fall order
            r["arms_back"] = arms_back(falls[i])  # the validation report's arm-pose axis: 0 arms forward, 1 back
            results.append(r)
            safe = "none" if r["best_safe_return"] is None else f"{r['best_safe_return']:.3f}"
            print(f"fall {i:3d}: arms back {r['arms_back']:.2f}  {'saved' if r['saved'] else 'head hit'} "
                  f"after {r['iterations']} iterations (cost {r['cost']:.3f}, freed {r['freed_cost']:.3f}; "
                  f"return {r['return']:.3f}, best head-safe return {safe}, freed {r['freed_return']:.3f})", flush=True)
            if args.json:  # after every fall: an interrupted search keeps what it found
                write_json_atomic(args.json, {"direction": args.direction, "settings": vars(args) | {"json": None},
                                              "falls": results, "wall_clock_s": time.perf_counter() - t0})
    locked = locked_head_hits(cfg, falls, args.seed)
    for r, hit in zip(results, locked):
        r["locked_head_hit"] = hit
    if args.json:
        write_json_atomic(args.json, {"direction": args.direction, "settings": vars(args) | {"json": None},
                                      "falls": results, "wall_clock_s": time.perf_counter() - t0})
    saved = sum(r["saved"] for r in results)
    print(f"{args.direction}: the oracle kept the head off the floor in {saved} of {len(results)} falls "
          f"({saved / len(results):.2f}; locked: {len(results) - sum(locked)}); {time.perf_counter() - t0:.0f} s")
    if args.objective == "reward":
        print(reward_alignment(results))
    for lo, hi in ((0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.01)):
        part = [r for r in results if lo <= r["arms_back"] < hi]
        if part:
            print(f"  arms back {lo:.2f}-{min(hi, 1.0):.2f}: oracle saved {sum(r['saved'] for r in part)} of {len(part)}, "
                  f"locked {sum(not r['locked_head_hit'] for r in part)}")


def _search(cfg: Any, args: argparse.Namespace, i: int, fall: FallSpec) -> dict[str, Any]:
    """CEM on fall ``i`` with the command line's settings (its own seed, ``--seed`` + i)."""
    torch.set_num_threads(args.threads)
    return save_fall(cfg, fall, population=args.population, elites=args.elites, iterations=args.iterations,
                     knots=args.knots, seed=args.seed + i, objective=args.objective)


def reward_alignment(results: list[dict[str, Any]]) -> str:
    """One line: how often the reward's best open-loop rollout hits the head although a head-safe
    rollout of lower return was seen, and by how much return the reward prefers it."""
    misaligned = [r for r in results if not r["saved"] and r["best_safe_return"] is not None]
    gap = np.mean([r["return"] - r["best_safe_return"] for r in misaligned]) if misaligned else 0.0
    unsaved = sum(not r["saved"] for r in results)
    return (f"reward objective: the best-return rollout hit the head in {unsaved} of {len(results)} falls; in "
            f"{len(misaligned)} of them a head-safe rollout was seen, {gap:.3f} lower in return on average")


def locked_head_hits(env_cfg: Any, falls: list[FallSpec], seed: int) -> list[bool]:
    """The locked baseline on the same falls at the same rate, for reference."""
    from omegaconf import OmegaConf

    from safefall.config import ControllerConfig
    from safefall.reporting.evaluate import make_controller, run_falls

    locked = make_controller(OmegaConf.create({"controller": OmegaConf.structured(ControllerConfig(name="locked"))}))
    cases, _ = run_falls(env_cfg, locked, falls, control_hz=float(env_cfg.control_hz), substeps=int(env_cfg.substeps),
                         seed=seed)
    return [bool(cases[f.name]["head_hit"]) for f in falls]


if __name__ == "__main__":
    main()
