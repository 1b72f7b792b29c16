import numpy as np, torch, time
torch.set_num_threads(1)
from safefall.api import env_config, fall_env
from safefall.reporting.oracle import knot_commands, rollout_costs
from safefall.reporting.validation import validation_falls
from safefall.simulation.falls import FixedFalls
cfg = env_config()
falls = validation_falls("forward", cfg.falls, 32, 20240)
env = fall_env(cfg, FixedFalls(falls), num_envs=len(falls), control_hz=100.0, seed=0, record_head_acceleration=False)
rng = np.random.default_rng(0)
shares = []
t = time.time()
for k in range(24):
    knots = 0.6 * rng.standard_normal((1, 8, 8)) if k else np.zeros((1, 8, 8))
    cmds = np.repeat(knot_commands(knots, 200), len(falls), axis=0)
    _, hit = rollout_costs(env, cmds)
    shares.append(1 - hit.mean())
    print(k, "freed" if k == 0 else "random", f"saved {1 - hit.mean():.2f}", f"{time.time() - t:.0f}s", flush=True)
s = np.array(shares[1:])
print(f"freed saves {shares[0]:.2f}; one random smooth sequence for every fall saves {s.mean():.2f} on average (min {s.min():.2f}, max {s.max():.2f}) of 32")
