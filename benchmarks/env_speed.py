"""Environment throughput against raw ``mujoco.mj_step`` on the same model, in the same run.

    python benchmarks/env_speed.py [--steps 200] [--repeats 3]

For N = 1 and N = 64 parallel falls, at 100 Hz (2 x 5 ms physics steps) and 1 kHz (1 x 1 ms),
it times the bare ``FallEnv`` and the training env (mass randomisation, low-pass filter,
observation assembly) stepping random actions, and a loop of ``mj_step`` over the same number of
falls and physics steps, starting from the same T0 fall. The ratio is env physics throughput over
raw ``mj_step`` throughput: 1.0 would mean the framework costs nothing on top of MuJoCo.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
import torch
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import step_mdp

from safefall.simulation.env import FallEnv
from safefall.simulation.falls import FixedFalls, test_cases
from safefall.simulation.transforms import ActionLowPass, ObservationAssembly


def time_env(env, steps: int) -> float:
    td = env.reset()
    action = torch.rand(env.batch_size + (8,)) * 2 - 1
    t = time.perf_counter()
    for _ in range(steps):
        td = step_mdp(env.step(td.set("action", action)))
    return time.perf_counter() - t


def time_raw(env: FallEnv, steps: int) -> float:
    """The same falls, physics steps and initial state, with nothing but mj_step."""
    env.reset()
    models, datas = env.models, env.datas
    ctrl = np.random.default_rng(0).uniform(-1, 1, 8)
    for d in datas:
        d.ctrl[:] = ctrl
    n_physics = steps * env.substeps
    t = time.perf_counter()
    for m, d in zip(models, datas):
        for _ in range(n_physics):
            mujoco.mj_step(m, d)
    return time.perf_counter() - t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200, help="control steps per measurement (one episode at 100 Hz)")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many runs")
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 64])
    args = parser.parse_args()
    torch.set_num_threads(1)
    t0 = test_cases("forward")[0]
    print(f"{'N':>3s} {'rate':>6s} {'variant':12s} {'fall-steps/s':>13s} {'physics steps/s':>16s} "
          f"{'raw mj_step/s':>14s} {'ratio':>6s}")
    for n in args.envs:
        for hz, sub in ((100.0, 2), (1000.0, 1)):
            bare = FallEnv(FixedFalls([t0]), n, control_hz=hz, substeps=sub, seed=0)
            train = TransformedEnv(FallEnv(FixedFalls([t0]), n, control_hz=hz, substeps=sub, seed=0),
                                   Compose(ActionLowPass(30.0, hz), ObservationAssembly()))
            raw = min(time_raw(bare, args.steps) for _ in range(args.repeats))
            raw_rate = n * args.steps * sub / raw
            for name, env in (("bare", bare), ("transformed", train)):
                wall = min(time_env(env, args.steps) for _ in range(args.repeats))
                fall_steps = n * args.steps / wall
                print(f"{n:3d} {hz:5.0f}Hz {name:12s} {fall_steps:13.0f} {fall_steps * sub:16.0f} "
                      f"{raw_rate:14.0f} {fall_steps * sub / raw_rate:6.2f}", flush=True)


if __name__ == "__main__":
    main()
