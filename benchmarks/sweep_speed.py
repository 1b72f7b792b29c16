"""The generalisation sweep as ``task=generalise`` runs it (batched envs, one policy call per control
step, one worker process per core) against the same falls run one at a time in one process,
in the same run.

    python benchmarks/sweep_speed.py [--step-deg 45] [--strengths 2] [--controller freed]

The default grid is 8 directions x 2 strengths x 3 arm poses = 48 falls at 1 kHz (the full sweep,
1,728 falls, is ``python run.py task=generalise``, which prints its own wall-clock). The policy is
a 2 x 512 SAC actor with random weights unless --controller freed/locked.
"""

from __future__ import annotations

import argparse
import time

import torch
from hydra import compose, initialize_config_dir
from torchrl.data import Bounded

from safefall.learning.agent import make_sac_agent
from safefall.config import register_configs
from safefall.reporting.evaluate import make_controller, policy_controller, run_falls
from safefall.reporting.sweeps import run_sweep, sweep_falls

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--step-deg", type=float, default=45.0)
    parser.add_argument("--strengths", type=int, default=2)
    parser.add_argument("--controller", default="policy", choices=["policy", "freed", "locked"])
    args = parser.parse_args()
    torch.set_num_threads(2)
    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["task=generalise", f"generalise.step_deg={args.step_deg}",
                                                        f"generalise.strengths={args.strengths}",
                                                        f"controller={'freed' if args.controller == 'policy' else args.controller}"])
    if args.controller == "policy":
        actor, _, _ = make_sac_agent(Bounded(-1, 1, shape=(8,)), torch.ones(97), cfg.agent)
        controller = policy_controller(actor)
    else:
        controller = make_controller(cfg)
    falls, _ = sweep_falls(cfg)
    kw = dict(control_hz=cfg.task.control_hz, substeps=cfg.task.substeps, seed=0)
    t = time.perf_counter()
    run_sweep(cfg, controller, falls)
    batched = time.perf_counter() - t
    t = time.perf_counter()
    for fall in falls:
        run_falls(cfg.env, controller, [fall], **kw)
    single = time.perf_counter() - t
    print(f"{len(falls)} falls at {cfg.task.control_hz:g} Hz, controller {args.controller}")
    print(f"batched, {cfg.generalise.workers or 'one per core'} workers: {batched:7.1f} s ({len(falls) * 2000 / batched:7.0f} fall-steps/s)")
    print(f"one at a time: {single:7.1f} s ({len(falls) * 2000 / single:7.0f} fall-steps/s)")
    print(f"ratio (one at a time / batched): {single / batched:.2f}")


if __name__ == "__main__":
    main()
