# @package _global_
# The fast preset's forward specialisation (composed after preset/fast.yaml when direction=forward;
# see conf/config.yaml). Forward falls kept hitting the head on the throughput levers alone (README,
# "Forward: what was measured"): this is the measured configuration that trained controllers/forward.
# Three things here are not in the thesis: the torso-tilt cost (the one change to the reward), the
# policy average (it changes only which policy is validated and shipped, not training) and the
# fall mixes (a share of training and validation falls on the strength diagonal and near the test
# cases' arm poses; README "The model").
agent:
  loss: fused             # the same SAC objectives as one LossModule (safefall/learning/fused_sac.py), ~1.4x faster per update
  hidden_units: 128       # 2 x 128: more updates per minute beat width on forward falls
  policy_average_tau: 5.0e-05  # validate and ship a Polyak average of the actor (time constant 20,000 updates)
train:
  updates_per_step: 0.5   # one update per two environment steps
  time_limit_min: 60      # 550,000-890,000 steps on this machine (the machine and its load vary)
env:
  reward:
    upright: 0.1          # -0.1 (1 - cos tilt) per control step ("U10"; 0.03 was "U3")
  falls:
    strength_diagonal_fraction: 0.5  # half the falls: tilt, speed and spin at one quantile (as T_F- / T_F+)
    named_arms_fraction: 0.5         # half the falls (independently): arms near T0's, T_AS's or T_AB's pose
