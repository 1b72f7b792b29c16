"""safefall's SAC against a textbook SAC in plain PyTorch: same tasks, same machine, one run.

    python benchmarks/learner_vs_reference.py [--tasks InvertedPendulum-v5:10000 Hopper-v5:100000]
                                             [--seed 0] [--threads 1] [--parallel]

"reference" is SAC v2 (Haarnoja et al. 2018b) as CleanRL's recipe has it, written here on plain
tensors: actor and twin Q-nets of 2 x 256 ReLU, Adam at 3e-4 (actor, alpha) and 1e-3 (Q-nets),
batch 256, gamma 0.99, Polyak targets at tau 0.005, entropy target -|A| with alpha tuned from 1,
1,000 uniformly random steps first, then one update per environment step. "safefall" is
``python run.py env=gym env.id=TASK train.steps=N`` with its defaults, run as a user runs it
(a subprocess, its own results.json). Each prints the mean return of its policy's mean action
over 10 episodes and its wall-clock; the ratio is safefall's over the reference's.

``--parallel`` runs the two sides of each task at once, each on its own core (a 2-core machine
then fits the Hopper row in about 55 minutes instead of 90); each side's wall-clock is then read
with the other side's job on the second core, the same load for both.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

ROOT = Path(__file__).resolve().parents[1]


def mlp(inputs: int, outputs: int, width: int = 256) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inputs, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU(),
                         nn.Linear(width, outputs))


class ReferenceSAC:
    """SAC v2 in plain PyTorch (the recipe in the module docstring)."""

    def __init__(self, obs_dim: int, act_dim: int, low: np.ndarray, high: np.ndarray, alpha_init: float = 1.0,
                 joint: bool = False, width: int = 256):
        """``alpha_init`` and ``joint`` (one step for all three losses, the actor's on the Q-nets
        before their step, as safefall's default ``agent.update_order=joint`` does) make the reference like safefall
        in one respect at a time, to measure what each difference costs."""
        self.joint = joint
        self.actor = mlp(obs_dim, 2 * act_dim, width)
        self.q = nn.ModuleList([mlp(obs_dim + act_dim, 1, width), mlp(obs_dim + act_dim, 1, width)])
        self.q_target = nn.ModuleList([mlp(obs_dim + act_dim, 1, width), mlp(obs_dim + act_dim, 1, width)])
        self.q_target.load_state_dict(self.q.state_dict())
        self.log_alpha = torch.full((1,), math.log(alpha_init), requires_grad=True)
        self.target_entropy = -float(act_dim)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=3e-4)
        self.q_opt = torch.optim.Adam(self.q.parameters(), lr=1e-3)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=3e-4)
        self.mid = torch.as_tensor((high + low) / 2, dtype=torch.float32)
        self.half = torch.as_tensor((high - low) / 2, dtype=torch.float32)

    def act(self, obs: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        loc, log_std = self.actor(obs).chunk(2, -1)
        std = log_std.clamp(-20.0, 2.0).exp()
        u = loc if deterministic else loc + std * torch.randn_like(loc)
        log_prob = (-0.5 * ((u - loc) / std) ** 2 - std.log() - 0.5 * math.log(2 * math.pi)).sum(-1)
        log_prob = log_prob - (2 * (math.log(2) - u - F.softplus(-2 * u))).sum(-1) - self.half.log().sum()
        return self.mid + self.half * torch.tanh(u), log_prob

    def min_q(self, nets: nn.ModuleList, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        x = torch.cat([obs, action], -1)
        return torch.min(nets[0](x), nets[1](x)).squeeze(-1)

    def update(self, obs, action, reward, next_obs, terminated, gamma: float = 0.99, tau: float = 0.005) -> None:
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            next_action, next_log_prob = self.act(next_obs)
            target = reward + gamma * (1 - terminated) * (self.min_q(self.q_target, next_obs, next_action)
                                                          - alpha * next_log_prob)
        x = torch.cat([obs, action], -1)
        q_loss = sum(F.mse_loss(net(x).squeeze(-1), target) for net in self.q)
        self.q_opt.zero_grad()
        if not self.joint:  # CleanRL's order: the critics step first, the actor then reads them updated
            q_loss.backward()
            self.q_opt.step()
        new_action, log_prob = self.act(obs)
        self.q.requires_grad_(False)  # the actor loss trains the actor only
        actor_loss = (alpha * log_prob - self.min_q(self.q, obs, new_action)).mean()
        self.q.requires_grad_(True)
        alpha_loss = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
        self.actor_opt.zero_grad()
        self.alpha_opt.zero_grad()
        # joint (safefall's order): every loss on the networks as they were, then all steps
        (actor_loss + alpha_loss + (q_loss if self.joint else 0.0)).backward()
        if self.joint:
            self.q_opt.step()
        self.actor_opt.step()
        self.alpha_opt.step()
        with torch.no_grad():
            for p, t in zip(self.q.parameters(), self.q_target.parameters()):
                t.lerp_(p, tau)


def run_reference(task: str, steps: int, seed: int, random_steps: int = 1000, batch: int = 256,
                  eval_episodes: int = 10, **variant) -> tuple[float, float]:
    """Train the reference for ``steps`` environment steps; (mean-action return, wall-clock s)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = gym.make(task)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    low, high = env.action_space.low, env.action_space.high
    agent = ReferenceSAC(obs_dim, act_dim, low, high, **variant)
    buf = {"obs": np.zeros((steps, obs_dim), np.float32), "action": np.zeros((steps, act_dim), np.float32),
           "reward": np.zeros(steps, np.float32), "next_obs": np.zeros((steps, obs_dim), np.float32),
           "terminated": np.zeros(steps, np.float32)}
    start = time.perf_counter()
    obs, _ = env.reset(seed=seed)
    for t in range(steps):
        if t < random_steps:
            action = rng.uniform(low, high).astype(np.float32)
        else:
            with torch.no_grad():
                action = agent.act(torch.as_tensor(obs, dtype=torch.float32))[0].numpy()
        next_obs, reward, terminated, truncated, _ = env.step(action)
        for key, value in (("obs", obs), ("action", action), ("reward", reward), ("next_obs", next_obs),
                           ("terminated", float(terminated))):
            buf[key][t] = value
        obs = next_obs
        if terminated or truncated:
            obs, _ = env.reset()
        if t >= random_steps:
            idx = rng.integers(0, t + 1, batch)
            agent.update(*(torch.as_tensor(buf[k][idx]) for k in ("obs", "action", "reward", "next_obs", "terminated")))
    wall = time.perf_counter() - start
    returns = []
    for episode in range(eval_episodes):
        obs, _ = env.reset(seed=10_000 + episode)
        total, done = 0.0, False
        while not done:
            with torch.no_grad():
                action = agent.act(torch.as_tensor(obs, dtype=torch.float32), deterministic=True)[0].numpy()
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns)), wall


def start_safefall(task: str, steps: int, seed: int, threads: int, extra: list[str], out: str) -> subprocess.Popen:
    """Start ``python run.py env=gym env.id=TASK train.steps=N`` as a user runs it, writing to ``out``."""
    return subprocess.Popen([sys.executable, "run.py", "env=gym", f"env.id={task}", f"train.steps={steps}",
                             f"seed={seed}", f"threads={threads}", "wandb.mode=disabled", "train.progress=false",
                             f"hydra.run.dir={out}", *extra], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


def finish_safefall(proc: subprocess.Popen, out: str, start: float) -> tuple[float, float]:
    """Wait for a run of :func:`start_safefall`; (mean-action return, wall-clock s since ``start``)."""
    _, stderr = proc.communicate()
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"safefall run failed (exit {proc.returncode}):\n{stderr[-3000:]}")
    results = json.loads((Path(out) / "results.json").read_text())
    return float(results["eval_return"]), wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=["InvertedPendulum-v5:10000", "Hopper-v5:100000"],
                        help="TASK:STEPS pairs")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--safefall-args", nargs="*", default=[], help="extra overrides for safefall's run")
    parser.add_argument("--only", choices=["both", "reference", "safefall"], default="both",
                        help="run one side (an ablation of the other side's run)")
    parser.add_argument("--reference-alpha-init", type=float, default=1.0,
                        help="the reference's initial alpha (1/|A| is the thesis's per-actuator start, agent.alpha_scale=per_actuator)")
    parser.add_argument("--reference-joint", action="store_true",
                        help="the reference steps all three losses at once, as safefall's default agent.update_order=joint does")
    parser.add_argument("--parallel", action="store_true",
                        help="run the two sides of each task at once, one core each (about 55 min for Hopper on 2 cores)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"{'task':24s} {'steps':>7s} {'reference':>10s} {'safefall':>9s} {'ratio':>6s} "
          f"{'ref. s':>7s} {'safefall s':>10s}", flush=True)
    for item in args.tasks:
        task, steps = item.split(":")
        nan = (float("nan"), float("nan"))
        run_ref = lambda: (run_reference(task, int(steps), args.seed, alpha_init=args.reference_alpha_init,  # noqa: E731
                                         joint=args.reference_joint) if args.only != "safefall" else nan)
        with tempfile.TemporaryDirectory() as out:
            if args.only == "reference":
                (ref, ref_s), (ours, ours_s) = run_ref(), nan
            else:  # --parallel: both at once, one core each; else one after the other
                if not args.parallel:
                    ref, ref_s = run_ref()
                start = time.perf_counter()
                proc = start_safefall(task, int(steps), args.seed, args.threads, args.safefall_args, out)
                if args.parallel:
                    ref, ref_s = run_ref()
                ours, ours_s = finish_safefall(proc, out, start)
        ratio = ours / ref if ref else float("nan")  # nan where a side was not run
        print(f"{task:24s} {int(steps):7d} {ref:10.1f} {ours:9.1f} {ratio:6.2f} {ref_s:7.0f} {ours_s:10.0f}", flush=True)


if __name__ == "__main__":
    main()
