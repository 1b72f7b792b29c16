"""Time per SAC update of safefall's training loop against a bare-PyTorch update, same run.

    python benchmarks/update_speed.py [--units 512 256] [--updates 200] [--threads 2]

"safefall" (``agent.loss=torchrl``), "fused" (``agent.loss=fused``) and, with ``--compile``,
"compiled" (``agent.compile=true``) and, with ``--crossq``, "crossq" (``agent.loss=crossq``, timed against
"manual v2", the forward preset's update) and, with ``--prioritised``, prioritised replay against uniform
(``agent.priority_alpha=0.6``, manual v2, a 10^6 buffer) are exactly what ``safefall.learning.train`` does per update: sample a
batch from the replay buffer (TorchRL ``ReplayBuffer``), the loss forward (``SACLoss`` v1, or
``safefall/learning/fused_sac.py``), one backward, one Adam step, the Polyak update. "bare" is the same SAC
v1 update written in plain PyTorch on the same networks (the actor, two Q-nets, value and value
target as ``nn.Module``s), the same batch size and optimiser, sampling by indexing preallocated
tensors, the same fused Adam. Each ratio is a time over bare's: the framework's overhead.
"""

from __future__ import annotations

import argparse
import copy
import math
import time

import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded

from safefall.learning.agent import LOG_STD_MAX, LOG_STD_MIN, make_loss_module, make_optimizer, make_sac_agent
from safefall.config import AgentConfig
from safefall.learning.replay import make_replay_buffer, prioritised_update
from safefall.learning.train import make_update

OBS, ACT = 97, 8


def fake_transitions(n: int) -> TensorDict:
    return TensorDict({"observation": torch.randn(n, OBS), "action": torch.rand(n, ACT) * 2 - 1,
                       ("next", "observation"): torch.randn(n, OBS), ("next", "reward"): torch.randn(n, 1),
                       ("next", "done"): torch.zeros(n, 1, dtype=torch.bool),
                       ("next", "terminated"): torch.zeros(n, 1, dtype=torch.bool)}, [n])


def time_safefall(cfg, data: TensorDict, updates: int, compile: bool = False, loss_kind: str = "torchrl",
                  version: str | None = None, priority_alpha: float = 0.0) -> float:
    cfg = OmegaConf.merge(cfg, {"loss": loss_kind, **({"version": version} if version else {})})
    actor, qvalue, value = make_sac_agent(Bounded(-1, 1, shape=(ACT,)), torch.ones(OBS), cfg)
    loss, target = make_loss_module(actor, qvalue, value, cfg, ACT, 0.0)
    opt = make_optimizer(loss, cfg)
    rb = make_replay_buffer(cfg.buffer_size, cfg.batch_size, priority_alpha=priority_alpha)
    rb.extend(data)
    update = make_update(loss, opt, target, compile=compile)

    def step():  # what the training loop does per update, prioritised or not
        if priority_alpha > 0:
            prioritised_update(rb, update)
        else:
            update(rb.sample())

    for _ in range(10):  # with compile: the compilation itself (~1 min), not timed
        step()
    t = time.perf_counter()
    for _ in range(updates):
        step()
    return (time.perf_counter() - t) / updates


class BareSAC:
    """SAC v1 (Eq. 3.2-3.9) in plain PyTorch on the same architecture."""

    def __init__(self, cfg):
        h = [cfg.hidden_units] * cfg.hidden_layers

        def mlp(i, o):
            layers, d = [], i
            for w in h:
                layers += [nn.Linear(d, w), nn.ReLU()]
                d = w
            return nn.Sequential(*layers, nn.Linear(d, o))
        self.actor, self.q1, self.q2 = mlp(OBS, 2 * ACT), mlp(OBS + ACT, 1), mlp(OBS + ACT, 1)
        self.v = mlp(OBS, 1)
        self.v_target = copy.deepcopy(self.v).requires_grad_(False)
        self.log_alpha = torch.zeros((), requires_grad=True)
        self.cfg = cfg
        nets = [p for m in (self.actor, self.q1, self.q2, self.v) for p in m.parameters()]
        self.opt = torch.optim.Adam([{"params": nets, "lr": cfg.lr}, {"params": [self.log_alpha], "lr": cfg.alpha_lr}],
                                    fused=True)

    def sample(self, obs):
        loc, log_std = self.actor(obs).chunk(2, -1)
        std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()
        u = loc + std * torch.randn_like(loc)
        a = torch.tanh(u)
        logp = (-0.5 * ((u - loc) / std) ** 2 - std.log() - 0.5 * math.log(2 * math.pi)).sum(-1)
        logp = logp - (2 * (math.log(2) - u - nn.functional.softplus(-2 * u))).sum(-1)
        return a, logp

    def update(self, obs, act, rew, next_obs, done):
        alpha = self.log_alpha.exp().detach()
        with torch.no_grad():
            q_target = rew + self.cfg.gamma * (1 - done) * self.v_target(next_obs).squeeze(-1)
        sa = torch.cat([obs, act], -1)
        q_loss = ((self.q1(sa).squeeze(-1) - q_target) ** 2).mean() + ((self.q2(sa).squeeze(-1) - q_target) ** 2).mean()
        a, logp = self.sample(obs)
        sa_pi = torch.cat([obs, a], -1)
        with torch.no_grad():
            v_target = torch.min(self.q1(sa_pi), self.q2(sa_pi)).squeeze(-1) - alpha * logp
        v_loss = ((self.v(obs).squeeze(-1) - v_target) ** 2).mean()
        actor_loss = (alpha * logp - q_pi_frozen(self, sa_pi)).mean()
        alpha_loss = -(self.log_alpha * logp.detach()).mean()
        self.opt.zero_grad(set_to_none=True)
        (q_loss + v_loss + actor_loss + alpha_loss).backward()
        self.opt.step()
        with torch.no_grad():
            for p, pt in zip(self.v.parameters(), self.v_target.parameters()):
                pt.lerp_(p, self.cfg.tau)


def q_pi_frozen(sac: BareSAC, sa_pi: torch.Tensor) -> torch.Tensor:
    """min(Q1, Q2) at the policy's action, differentiable in the action only (the actor's loss)."""
    for p in list(sac.q1.parameters()) + list(sac.q2.parameters()):
        p.requires_grad_(False)
    q = torch.min(sac.q1(sa_pi), sac.q2(sa_pi)).squeeze(-1)
    for p in list(sac.q1.parameters()) + list(sac.q2.parameters()):
        p.requires_grad_(True)
    return q


def time_bare(cfg, data: TensorDict, updates: int) -> float:
    sac = BareSAC(cfg)
    obs, act = data["observation"], data["action"]
    rew, nxt = data["next", "reward"].squeeze(-1), data["next", "observation"]
    done = data["next", "done"].squeeze(-1).float()
    n = obs.shape[0]

    def step():
        i = torch.randint(n, (cfg.batch_size,))
        sac.update(obs[i], act[i], rew[i], nxt[i], done[i])
    for _ in range(10):
        step()
    t = time.perf_counter()
    for _ in range(updates):
        step()
    return (time.perf_counter() - t) / updates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--units", type=int, nargs="+", default=[512, 256])
    parser.add_argument("--updates", type=int, default=200)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--compile", action="store_true", help="also time agent.compile=true (compiles ~1 min each)")
    parser.add_argument("--crossq", action="store_true",
                        help="also time agent.loss=crossq against agent.loss=manual, both SAC v2 (no V; crossq has no targets)")
    parser.add_argument("--prioritised", action="store_true",
                        help="only time agent.priority_alpha=0.6 against uniform replay, agent.loss=manual v2, in a "
                             "10^6-transition buffer holding --held (the forward preset's buffer)")
    parser.add_argument("--held", type=int, default=500000)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    if args.prioritised:
        data = fake_transitions(args.held)
        print(f"threads={args.threads} batch={args.batch_size} updates={args.updates} held={args.held} of 10^6")
        print(f"{'units':>5s} {'uniform ms':>11s} {'prioritised ms':>15s} {'ratio':>6s}")
        for units in args.units:
            cfg = OmegaConf.structured(AgentConfig(hidden_units=units, batch_size=args.batch_size, buffer_size=10**6))
            uniform = time_safefall(cfg, data, args.updates, loss_kind="manual", version="v2")
            prioritised = time_safefall(cfg, data, args.updates, loss_kind="manual", version="v2", priority_alpha=0.6)
            print(f"{units:5d} {uniform * 1e3:11.2f} {prioritised * 1e3:15.2f} {prioritised / uniform:6.2f}", flush=True)
        return
    data = fake_transitions(20000)
    print(f"threads={args.threads} batch={args.batch_size} updates={args.updates}")
    print(f"{'units':>5s} {'safefall ms':>12s} {'bare ms':>8s} {'ratio':>6s} {'fused ms':>9s} {'ratio':>6s}"
          + f" {'manual ms':>10s} {'ratio':>6s}" + (f" {'compiled ms':>12s} {'ratio':>6s}" if args.compile else "")
          + (f" {'manual v2 ms':>13s} {'crossq ms':>10s} {'/ manual v2':>11s}" if args.crossq else ""))
    for units in args.units:
        cfg = OmegaConf.structured(AgentConfig(hidden_units=units, batch_size=args.batch_size))
        ours = time_safefall(cfg, data, args.updates)
        bare = time_bare(cfg, data, args.updates)
        fused = time_safefall(cfg, data, args.updates, loss_kind="fused")
        manual = time_safefall(cfg, data, args.updates, loss_kind="manual")
        line = (f"{units:5d} {ours * 1e3:12.2f} {bare * 1e3:8.2f} {ours / bare:6.2f} {fused * 1e3:9.2f} {fused / bare:6.2f}"
                f" {manual * 1e3:10.2f} {manual / bare:6.2f}")
        if args.compile:
            compiled = time_safefall(cfg, data, args.updates, compile=True)
            line += f" {compiled * 1e3:12.2f} {compiled / bare:6.2f}"
        if args.crossq:
            manual2 = time_safefall(cfg, data, args.updates, loss_kind="manual", version="v2")
            crossq = time_safefall(cfg, data, args.updates, loss_kind="crossq", version="v2")
            line += f" {manual2 * 1e3:13.2f} {crossq * 1e3:10.2f} {crossq / manual2:11.2f}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
