# @package _global_
# The fast preset (issue 5): what trains most per minute on two CPU cores, measured (README,
# "Training fast"). Against Table 1 it changes only throughput levers: narrower networks, a
# larger batch, four falls stepped together and one update per four environment steps, so the
# 1-core update (~19 ms) is spent on four times as much fresh data. 50 minutes of wall-clock per
# controller, two controllers side by side (threads=1 each), validated every 40,000 steps.
# Each direction adds its own part: conf/preset_direction/fast_forward.yaml (controllers/forward; any, left and right share its fast_learner.yaml) and
# fast_backward.yaml (controllers/backward: forward's learner without its torso-tilt cost, 55 minutes).
agent:
  hidden_units: 256
  batch_size: 256
env:
  num_envs: 4
train:
  steps: 3000000            # an upper bound: the time limit ends the run
  time_limit_min: 50
  updates_per_step: 0.25
  validate_every_steps: 40000
  checkpoint_every_steps: 80000
  log_every_steps: 20000
