# @package _global_
# The fast preset's forward specialisation (composed after preset/fast.yaml when direction=forward;
# see conf/config.yaml). Forward falls kept hitting the head on the throughput levers alone (README,
# "Forward: what was measured"): this is the measured configuration that trained controllers/forward.
# The torso-tilt cost is the one change to the reward, and it is not in the thesis; the policy
# average changes only which policy is validated and shipped, not training.
agent:
  loss: fused             # the same SAC objectives as one LossModule (safefall/fused_sac.py), ~1.4x faster per update
  hidden_units: 128       # 2 x 128: more updates per minute beat width on forward falls
  policy_average_tau: 5.0e-05  # validate and ship a Polyak average of the actor (time constant 20,000 updates)
train:
  updates_per_step: 0.5   # one update per two environment steps
  time_limit_min: 60      # 830,000-890,000 steps on this machine (minutes vary with load)
env:
  reward:
    upright: 0.1          # -0.1 (1 - cos tilt) per control step ("U10"; 0.03 was "U3")
