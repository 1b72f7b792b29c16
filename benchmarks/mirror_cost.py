"""What mirror augmentation (``train.mirror_fraction``) adds to a training update, same run.

    python benchmarks/mirror_cost.py [--updates 500] [--threads 1]

Each timed step is what ``safefall.learning.train`` does per update with the fast presets'
learner (``agent.loss=manual``, SAC v2, 2 x 128, batch 256): sample a minibatch from the replay
buffer, one update. "plain" samples as the thesis does; "mirror" has the sample-time
``MirrorAugmentation`` at 0.5 on the same buffer. The ratio is mirror's time over plain's.
"""

from __future__ import annotations

import argparse
import time

import torch
from omegaconf import OmegaConf
from torchrl.data import Bounded

from safefall.config import AgentConfig
from safefall.learning.agent import make_loss_module, make_optimizer, make_sac_agent
from safefall.learning.replay import MirrorAugmentation, make_replay_buffer
from safefall.learning.train import make_update
from safefall.simulation.env import policy_observation_keys
from safefall.simulation.model import default_humanoid
from safefall.simulation.symmetry import action_mirror, observation_mirror

from update_speed import ACT, OBS, fake_transitions  # noqa: E402  (benchmarks/ is the script's directory)


def time_updates(cfg, data, updates: int, transform) -> float:
    actor, qvalue, value = make_sac_agent(Bounded(-1, 1, shape=(ACT,)), torch.ones(OBS), cfg)
    loss, target = make_loss_module(actor, qvalue, value, cfg, ACT, 0.0)
    rb = make_replay_buffer(cfg.buffer_size, cfg.batch_size, transform=transform)
    rb.extend(data)
    update = make_update(loss, make_optimizer(loss, cfg), target)
    for _ in range(20):
        update(rb.sample())
    t = time.perf_counter()
    for _ in range(updates):
        update(rb.sample())
    return (time.perf_counter() - t) / updates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=500)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cfg = OmegaConf.merge(OmegaConf.structured(AgentConfig), {"loss": "manual", "version": "v2", "hidden_units": 128,
                                                            "batch_size": 256, "buffer_size": 1_000_000})
    humanoid = default_humanoid()
    mirror = MirrorAugmentation(observation_mirror(humanoid, policy_observation_keys(False)), action_mirror(humanoid), 0.5)
    data = fake_transitions(200_000)
    plain = time_updates(cfg, data, args.updates, None)
    mirrored = time_updates(cfg, data, args.updates, mirror)
    print(f"per update (sample + SAC step), {args.updates} updates, {args.threads} thread(s):")
    print(f"  plain   {1e3 * plain:.2f} ms")
    print(f"  mirror  {1e3 * mirrored:.2f} ms   ratio {mirrored / plain:.2f}")


if __name__ == "__main__":
    main()
