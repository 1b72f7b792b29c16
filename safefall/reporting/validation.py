"""Validation falls: how the checkpoint that ships is chosen, and the learning curve.

A policy picked by its score on the nine test cases says nothing about the next fall (the cases
are what we report). So training scores its policy's mean action, every
``train.validate_every_steps``, on ``train.validation_falls`` falls drawn from the *training*
distribution (section 4.1.2, mass included) with their own seed (``train.validation_seed``), and
keeps the policy with the lowest head-hit rate there (ties: the lower mean head impact velocity).
The nine test cases are run at the same moments, at the test rate (1 kHz, section 4.2), but only
to draw the learning curve.

The validation falls run at ``train.validation_hz`` (default: the 100 Hz training rate), because
the number of falls matters more than the rate: measured on one forward policy, a fall's head hit
agrees between 100 Hz and 1 kHz in 85-88 % of 128 falls and the two head-hit rates differ by
0.02-0.04, while one fall costs a tenth at 100 Hz. A head hit is a noisy outcome of a fall (a
checkpoint at 0.28 on 64 falls scored 0.45 on 128 others), so 256 falls keep the standard error of
the rate near 0.03.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from safefall.config import as_dataclass, load_run_config
from safefall.reporting.evaluate import Controller, load_policy, run_baseline, run_falls
from safefall.simulation.falls import MIX_FRACTIONS, FallSampler, FallsConfig, FallSpec, arm_pose, shoulder_back_halves, test_cases


def validation_falls(direction: str, falls_cfg: Any, count: int, seed: int, randomise_mass: bool = True) -> list[FallSpec]:
    """``count`` training-distribution falls of ``direction`` (mass drawn from its range, as in
    training), reproducible from ``seed`` alone; with every deviation from 4.1.2 the run's
    ``env.falls`` switches on (the training sampler, ``FallSampler``)."""
    sampler = FallSampler(direction, as_dataclass(FallsConfig, falls_cfg), randomise_mass)
    falls = sampler.sample(np.random.default_rng(seed), count)
    return [replace(f, name=f"V{i:03d}") for i, f in enumerate(falls)]


def control_rate(env_cfg: Any, hz: float | None) -> tuple[float, int]:
    """(control rate, physics substeps) for falls run at ``hz``, keeping the training physics
    timestep's ratio; ``None`` is the training rate itself."""
    if not hz:
        return float(env_cfg.control_hz), int(env_cfg.substeps)
    return float(hz), max(1, int(round(env_cfg.control_hz * env_cfg.substeps / hz)))


@dataclass(frozen=True)
class Score:
    """One validation: head-hit rate and mean head impact velocity (m/s) of the validation falls,
    head hits among the nine test cases."""

    head_hit_rate: float
    head_velocity_mps: float
    test_head_hits: int
    test_cases: int

    def better_than(self, other: "Score | None") -> bool:
        """Checkpoint selection: fewer validation head hits, then slower head impacts."""
        if other is None:
            return True
        return (self.head_hit_rate, self.head_velocity_mps) < (other.head_hit_rate, other.head_velocity_mps)


class Validator:
    """Scores a controller on the validation falls and the nine test cases of one direction."""

    def __init__(self, cfg: Any):
        self.env_cfg = cfg.env
        self.falls = validation_falls(cfg.direction.name, cfg.env.falls, int(cfg.train.validation_falls),
                                      int(cfg.train.validation_seed))
        self.cases = test_cases(cfg.direction.name, as_dataclass(FallsConfig, cfg.env.falls))
        hz = cfg.train.validation_hz
        self.validation_rate = control_rate(cfg.env, hz)
        self.test_rate = (float(cfg.task.control_hz), int(cfg.task.substeps))
        self.seed = int(cfg.train.validation_seed)

    def run(self, controller: Controller, sums: bool = False) -> dict[str, dict[str, Any]]:
        """Each validation fall's impacts (by fall name), at the validation rate; with ``sums``,
        its reward terms summed over the episode too (``run_falls``)."""
        results, _ = run_falls(self.env_cfg, controller, self.falls, control_hz=self.validation_rate[0],
                               substeps=self.validation_rate[1], seed=self.seed, sums=sums)
        return results

    def __call__(self, controller: Controller) -> Score:
        results = self.run(controller)
        tests, _ = run_falls(self.env_cfg, controller, self.cases, control_hz=self.test_rate[0],
                             substeps=self.test_rate[1], seed=self.seed)
        results.update(tests)
        val = [results[f.name] for f in self.falls]
        # head impact velocity of a fall that does not hit the head counts as 0 m/s
        velocity = [c["bodies"]["head"]["impact_velocity_mps"] if c["head_hit"] else 0.0 for c in val]
        return Score(head_hit_rate=float(np.mean([c["head_hit"] for c in val])),
                     head_velocity_mps=float(np.mean(velocity)),
                     test_head_hits=int(sum(results[c.name]["head_hit"] for c in self.cases)),
                     test_cases=len(self.cases))


def arms_back(fall: FallSpec) -> float:
    """How far behind the body a fall's arms point: 0 with both shoulders (shoulder2) at the
    forward end of their range, 1 at the backward end (T_AB's -85 / +85 deg, reference-facts).

    Training falls draw the arms uniformly (4.1.2), and the co-contracted arms are the only thing
    that can catch the torso of a forward fall, so this one number sorts validation falls by how
    much help the legs get."""
    arms = {**arm_pose("mid"), **fall.arms}
    scores = [0.5 + 0.5 * (arms[j] - mid) / (back - mid) for j, (mid, back) in shoulder_back_halves().items()]
    return float(np.mean(scores))


def head_hits_by_arms(falls: list[FallSpec], hits: dict[str, list[bool]],
                      edges: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)) -> list[dict[str, Any]]:
    """Head-hit rate of each controller in ``hits`` (controller -> one bool per fall) by the
    falls' ``arms_back`` score, binned by ``edges`` (the last bin includes 1)."""
    score = np.array([arms_back(f) for f in falls])
    rows = []
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        inside = (score >= lo) & ((score <= hi) if i == len(edges) - 2 else (score < hi))
        row: dict[str, Any] = {"arms_back": [lo, hi], "falls": int(inside.sum())}
        for name, h in hits.items():
            h = np.asarray(h, dtype=float)
            row[name] = float(h[inside].mean()) if inside.any() else None
        rows.append(row)
    return rows


def torso_waist_contact_rate(results: dict[str, dict[str, Any]], falls: list[FallSpec], above_n: float = 0.0) -> float:
    """Share of ``falls`` whose torso or waist (Table 2's category) took a contact force above
    ``above_n`` newtons. Issue 17's nine-case criterion is a torso/waist force no higher than
    locked's, and locked's is 0 N in every forward case (its head lands first), so one case decides
    it; this is the criterion over the training distribution (locked forward: 0.20 of the uniform
    validation falls, docs/experiments.md). It compares ``max_force_N``, as the scorecard's
    criterion does, not the category's ``hit`` flag (contacts from ``env.contact_force_threshold_n``)."""
    return float(np.mean([results[f.name]["categories"]["torso_waist"]["max_force_N"] > above_n for f in falls]))


def near_case_falls(cases: list[FallSpec], copies: int, jitter: float) -> list[FallSpec]:
    """``copies`` of every test case with the training falls' uniform jitter on every initial
    position and velocity (4.1.2; reference-facts), named ``CASE#k``. A case's head hit is one
    outcome of one fall; the share of hits among its jittered copies says whether that outcome is
    the controller's or the coin's."""
    if copies < 1:
        raise ValueError(f"copies must be >= 1, got {copies}")
    return [replace(c, name=f"{c.name}#{k}", jitter=jitter) for c in cases for k in range(copies)]


def head_hits_near_cases(cases: list[FallSpec], results: dict[str, dict[str, Any]], copies: int) -> dict[str, float]:
    """Share of each case's jittered copies (``near_case_falls``) that hit the head."""
    return {c.name: float(np.mean([results[f"{c.name}#{k}"]["head_hit"] for k in range(copies)])) for c in cases}


def sums_by_head_hit(cases: dict[str, dict[str, Any]]) -> dict[str, dict[str, float | None]]:
    """Mean ``episode_sums`` (from ``run_falls(..., sums=True)``) over the falls that hit the head
    and those that do not: how much of a head hit the reward terms see, and how the fall ends."""
    hit = [c for c in cases.values() if c["head_hit"]]
    miss = [c for c in cases.values() if not c["head_hit"]]
    keys = next(iter(cases.values()))["episode_sums"].keys()
    mean = lambda group, k: float(np.mean([c["episode_sums"][k] for c in group])) if group else None  # noqa: E731
    return {k: {"head_hit": mean(hit, k), "no_head_hit": mean(miss, k)} for k in keys}


def format_by_arms(rows: list[dict[str, Any]]) -> str:
    """``head_hits_by_arms`` as a text table, one row per arms-back bin."""
    names = [k for k in rows[0] if k not in ("arms_back", "falls")]
    lines = ["arms back    falls  " + "  ".join(f"{n:>8s}" for n in names)]
    for r in rows:
        rates = "  ".join("       -" if r[n] is None else f"{r[n]:8.2f}" for n in names)
        lines.append(f"{r['arms_back'][0]:.2f}-{r['arms_back'][1]:.2f}  {r['falls']:6d}  {rates}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Head-hit rate of a trained policy and the locked baseline on a run's validation falls, by
    how far back the arms point (``arms_back``): where the remaining head hits come from."""
    import argparse
    import json
    from pathlib import Path

    from omegaconf import OmegaConf

    parser = argparse.ArgumentParser(prog="python -m safefall.reporting.validation", description=main.__doc__)
    parser.add_argument("checkpoint", help="a run directory or controller folder (policy.pt + config.yaml)")
    parser.add_argument("--falls", type=int, default=None, help="validation falls (default: the run's)")
    parser.add_argument("--hz", type=float, default=None,
                        help="control rate of the falls (default: the run's validation rate); 1000 is the "
                             "test cases' rate, to see whether the rate changes the ranking")
    parser.add_argument("--near-cases", type=int, default=0, metavar="N",
                        help="instead: run N jittered copies of each test case (the training jitter) at the test "
                             "rate (or --hz) and print each case's share of head hits")
    parser.add_argument("--uniform", action="store_true",
                        help="draw the validation falls from 4.1.2's uniform ranges, the run's fall mixes "
                             "(env.falls.*_fraction) off: rates comparable across runs trained on other mixes")
    parser.add_argument("--seed", type=int, default=None,
                        help="draw the falls from this seed instead of the run's train.validation_seed: falls "
                             "that selected no checkpoint, so the rate carries no selection bias")
    parser.add_argument("--mirror-average", action="store_true",
                        help="also the policy averaged with its mirror image (controller.mirror_average), "
                             "a column 'mirror_avg' between the policy and locked; 'policy' is then the "
                             "checkpoint alone, even for a folder that acts averaged")
    parser.add_argument("--rest-hold", action="store_true",
                        help="also the policy holding still once the fall is over (controller.rest_hold), "
                             "a column 'rest_hold' between the policy and locked")
    parser.add_argument("--lock", default=None, metavar="DIRS",
                        help="also the policy with the falls sensed near these axes (comma-separated, e.g. "
                             "left,right) held locked from their start (controller.lock_directions), a column "
                             "'lock' between the policy and locked")
    parser.add_argument("--lock-halfwidth", type=float, default=None, metavar="DEG",
                        help="with --lock: how far off each axis a fall is locked (default: the folder's, else 37.5)")
    parser.add_argument("--route", default=None, metavar="AXIS=TARGET,...",
                        help="also the policy as a fall state machine (controller.route): falls sensed near each "
                             "AXIS at their start go to TARGET (locked, freed, a controller folder, or mirror:FOLDER, "
                             "its mirror image), e.g. backward=controllers/backward,left=DIR,right=mirror:DIR; "
                             "a column 'route' between the policy and locked")
    parser.add_argument("--route-halfwidth", type=float, default=None, metavar="DEG",
                        help="with --route: how far off each axis a fall goes to its controller (default 45)")
    parser.add_argument("--json", default=None, help="also write the table here")
    parser.add_argument("--terms", action="store_true",
                        help="also print each reward term and the torso tilt, summed over the episode, "
                             "averaged over the falls that hit the head and those that do not")
    args = parser.parse_args(argv)
    folder = Path(args.checkpoint)
    if not (folder / "config.yaml").is_file():
        raise SystemExit(f"{folder}: no config.yaml; give a run directory or a shipped controller folder")
    cfg = load_run_config(folder / "config.yaml")
    overrides = {"validation_falls": args.falls, "validation_hz": args.hz, "validation_seed": args.seed}
    cfg = OmegaConf.merge(cfg, {"train": {k: v for k, v in overrides.items() if v is not None}})
    if args.uniform:
        cfg = OmegaConf.merge(cfg, {"env": {"falls": {k: 0.0 for k in MIX_FRACTIONS}}})
    validator = Validator(cfg)  # the run's own validation falls, rate and seed
    if args.near_cases:
        _near_cases(cfg, folder, validator, args)
        return
    falls, hz = validator.falls, validator.validation_rate[0]
    hits = {}
    waist = {}
    terms = {}
    for name, controller in _policy_and_locked(cfg, folder, args.mirror_average, args.rest_hold, _lock(args),
                                               _route(args)):
        results = validator.run(controller, sums=args.terms)
        hits[name] = [bool(results[f.name]["head_hit"]) for f in falls]
        waist[name] = torso_waist_contact_rate(results, falls)
        if args.terms:
            terms[name] = sums_by_head_hit(results)
    rows = head_hits_by_arms(falls, hits)
    print(f"{cfg.direction.name}, {len(falls)} validation falls at {hz:g} Hz; overall head-hit rate: "
          + ", ".join(f"{n} {np.mean(h):.2f}" for n, h in hits.items()))
    print(format_by_arms(rows))
    print("torso or waist contact (any force): " + ", ".join(f"{n} {r:.2f}" for n, r in waist.items()))
    cell = lambda x: "       -" if x is None else f"{x:8.3f}"  # noqa: E731
    for name, table in terms.items():
        print(f"{name}: episode sums, mean over falls that hit the head / that do not")
        for k, v in table.items():
            print(f"  {k:11s} {cell(v['head_hit'])} / {cell(v['no_head_hit'])}")
    if args.json:
        Path(args.json).write_text(json.dumps({"direction": cfg.direction.name, "falls": len(falls),
                                               "seed": validator.seed, "control_hz": hz, "rows": rows,
                                               "torso_waist_contact_rate": waist, "episode_sums": terms}, indent=1))


def _lock(args: Any) -> tuple[list[str], float | None] | None:
    """``--lock`` / ``--lock-halfwidth`` as (directions, half-width); None without ``--lock``."""
    from safefall.simulation.falls import DIRECTIONS

    if args.lock is None:
        return None
    directions = [d.strip() for d in args.lock.split(",") if d.strip()]
    unknown = [d for d in directions if d not in DIRECTIONS]
    if unknown or not directions:
        raise SystemExit(f"--lock {args.lock!r}: unknown direction(s) {unknown}; valid choices: {list(DIRECTIONS)}")
    if args.lock_halfwidth is not None and not 0 < args.lock_halfwidth <= 180:
        raise SystemExit(f"--lock-halfwidth {args.lock_halfwidth} must be in (0, 180]")
    return directions, args.lock_halfwidth


def _route(args: Any) -> tuple[dict[str, str], float | None] | None:
    """``--route`` / ``--route-halfwidth`` as (axis -> target, half-width); None without ``--route``."""
    from safefall.config import ConfigError, check_route

    if args.route is None:
        return None
    pairs = [p.strip() for p in args.route.split(",") if p.strip()]
    if not pairs or not all(p.count("=") == 1 for p in pairs):
        raise SystemExit(f"--route {args.route!r}: give AXIS=TARGET pairs, comma-separated, e.g. "
                         "backward=controllers/backward,left=locked")
    route = dict(p.split("=") for p in pairs)
    try:
        check_route(route, args.route_halfwidth)
    except ConfigError as err:
        raise SystemExit(f"--route: {err}") from None
    return route, args.route_halfwidth


def _policy_and_locked(cfg: Any, folder: Any, mirror_average: bool = False, rest_hold: bool = False,
                       lock: tuple[list[str], float | None] | None = None,
                       route: tuple[dict[str, str], float | None] | None = None) -> list[tuple[str, Controller]]:
    """The report's columns: the trained policy in ``folder`` as its folder configures it, with
    ``mirror_average`` the policy alone and the policy averaged with its mirror image, with ``rest_hold`` also the
    policy holding still once the fall is over, with ``lock`` also the policy with the falls near
    those axes held locked, with ``route`` also the policy handing the falls near those axes to
    other controllers, and the locked baseline."""
    policy = load_policy(folder, mirror_average=False if mirror_average else None)  # None: as the folder acts
    mirrored = [("mirror_avg", load_policy(folder, mirror_average=True))] if mirror_average else []
    held = [("rest_hold", load_policy(folder, rest_hold=True))] if rest_hold else []
    gated = [("lock", load_policy(folder, lock_directions=lock[0], lock_halfwidth_deg=lock[1]))] if lock else []
    routed = [("route", load_policy(folder, route=route[0], route_halfwidth_deg=route[1]))] if route else []
    return [("policy", policy), *mirrored, *held, *gated, *routed,
            ("locked", run_baseline(cfg, "locked"))]


def _near_cases(cfg: Any, folder: Any, validator: Validator, args: Any) -> None:
    """``--near-cases N``: each test case's head-hit share over N jittered copies, policy and locked."""
    import json
    from pathlib import Path

    falls = near_case_falls(validator.cases, args.near_cases, float(cfg.env.falls.jitter))
    hz, substeps = control_rate(cfg.env, args.hz) if args.hz else validator.test_rate
    table = {}
    for name, controller in _policy_and_locked(cfg, folder, args.mirror_average, args.rest_hold, _lock(args),
                                               _route(args)):
        results, _ = run_falls(cfg.env, controller, falls, control_hz=hz, substeps=substeps, seed=validator.seed)
        table[name] = head_hits_near_cases(validator.cases, results, args.near_cases)
    print(f"{cfg.direction.name}: head-hit share over {args.near_cases} jittered copies of each test case "
          f"(jitter {cfg.env.falls.jitter:g}) at {hz:g} Hz")
    print("case    " + "  ".join(f"{n:>8s}" for n in table))
    for case in validator.cases:
        print(f"{case.name:6s}  " + "  ".join(f"{table[n][case.name]:8.2f}" for n in table))
    print("sum     " + "  ".join(f"{sum(t.values()):8.2f}" for t in table.values()) + "   (expected head hits of 9)")
    if args.json:
        Path(args.json).write_text(json.dumps({"direction": cfg.direction.name, "copies": args.near_cases,
                                               "jitter": float(cfg.env.falls.jitter), "control_hz": hz,
                                               "head_hit_share": table}, indent=1))


if __name__ == "__main__":
    main()
