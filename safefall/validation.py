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

from safefall.config import fall_ranges
from safefall.evaluate import Controller, run_falls
from safefall.falls import FallSampler, FallSpec, test_cases


def validation_falls(direction: str, ranges_cfg: Any, count: int, seed: int) -> list[FallSpec]:
    """``count`` training-distribution falls of ``direction`` (mass drawn from its range, as
    ``MassRandomisation`` does in training), reproducible from ``seed`` alone."""
    ranges = fall_ranges(ranges_cfg)
    rng = np.random.default_rng(seed)
    falls = FallSampler(direction, ranges).sample(rng, count)
    return [replace(f, name=f"V{i:03d}", mass_kg=float(rng.uniform(*ranges.mass_kg))) for i, f in enumerate(falls)]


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
        self.cases = test_cases(cfg.direction.name, fall_ranges(cfg.env.falls))
        hz = cfg.train.validation_hz
        self.validation_rate = (float(hz or cfg.env.control_hz), int(cfg.env.substeps) if not hz else
                                max(1, int(round(cfg.env.control_hz * cfg.env.substeps / hz))))
        self.test_rate = (float(cfg.task.control_hz), int(cfg.task.substeps))
        self.seed = int(cfg.train.validation_seed)

    def __call__(self, controller: Controller) -> Score:
        results, _ = run_falls(self.env_cfg, controller, self.falls, control_hz=self.validation_rate[0],
                               substeps=self.validation_rate[1], seed=self.seed)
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
