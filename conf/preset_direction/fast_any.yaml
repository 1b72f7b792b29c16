# @package _global_
# The fast preset's any-direction specialisation (composed after preset/fast.yaml when
# direction=any; see conf/config.yaml): what trains controllers/any (issue 18). It is the forward
# part (fast_forward.yaml) unchanged except for the time limit: the textbook SAC v2 learner of
# env=gym (lr 3e-4 / 1e-3, a 10^6 buffer, fused loss) on 2 x 128 networks with one update per two
# steps, the torso-tilt cost and the Polyak-averaged actor. Forward's configuration rather than
# backward's because it takes twice the steps per minute, and one policy for the whole circle has
# four directions' worth of falls to learn. Validation draws its 256 falls over the full circle.
agent:
  loss: fused             # the same SAC objectives as one LossModule (safefall/learning/fused_sac.py)
  version: v2             # Haarnoja et al. 2018b: twin target Q-nets, no V (Table 1's v1: agent.version=v1)
  lr: 3.0e-4              # actor (Table 1: 1e-4 for every network)
  critic_lr: 1.0e-3       # Q-nets
  buffer_size: 1000000    # Table 1: 20,000
  hidden_units: 128       # 2 x 128, as forward
  policy_average_tau: 5.0e-05  # validate and ship a Polyak average of the actor (time constant 20,000 updates)
train:
  updates_per_step: 0.5   # one update per two environment steps
  time_limit_min: 105     # issue 18 allows 120 per seed on this machine, two runs side by side
env:
  reward:
    upright: 0.1          # -0.1 (1 - cos tilt) per control step ("U10")
