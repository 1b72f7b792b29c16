"""python forward-v2-trunkrot0.01-torso-spin.py RUN... : the torso's angular speed after knee impact (what env.reward.trunk_rotation charges), 128 uniform forward falls at 100 Hz, policy alone."""
import sys, numpy as np, torch
from torchrl.envs.utils import step_mdp
from safefall.api import load_controller, make_env
torch.set_num_threads(1)
for run in sys.argv[1:]:
    pol = load_controller(run, mirror_average=False)
    env = make_env("forward", num_envs=128, seed=4242, env=pol.env_config, **{"reward.trunk_rotation": 1.0})
    td = env.reset(); spin = np.zeros(128); steps = np.zeros(128); peak = np.zeros(128)
    with torch.no_grad():
        for _ in range(200):
            td = env.step(pol(td))
            c = -td["next", "reward_terms", "trunk_rotation"].squeeze(-1).numpy()
            spin += c; steps += c > 0; peak = np.maximum(peak, c)
            last = td["next"]
            td = step_mdp(td)
    hit = last["impacts", "hit"][:, 0].numpy()
    print(f"{run}: head hits {hit.mean():.3f}; knee landed {np.mean(steps>0):.2f}; sum w^2 after knees, median {np.median(spin):.0f} mean {spin.mean():.0f} (rad/s)^2; rms {np.sqrt(spin.sum()/max(steps.sum(),1)):.2f} rad/s; peak median {np.sqrt(np.median(peak)):.1f} rad/s")
