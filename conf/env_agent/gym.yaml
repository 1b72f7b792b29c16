# @package _global_
# What env=gym changes beyond the environment (composed after the direction and preset groups;
# see conf/config.yaml): the textbook SAC of Haarnoja et al. 2018b with CleanRL's and Stable-
# Baselines3's hyperparameters, for Gymnasium tasks, where the thesis's Table 1 was never tuned.
# Every key can still be overridden on the command line. benchmarks/learner_vs_reference.py holds
# it to a plain-PyTorch SAC on InvertedPendulum-v5 and Hopper-v5.
agent:
  version: v2             # target Q-nets, no state-value network
  hidden_units: 256       # 2 x 256
  lr: 3.0e-4              # actor
  critic_lr: 1.0e-3       # Q-nets
  batch_size: 256
  buffer_size: 1000000    # every transition of a run of up to a million steps
  tau: 0.005              # Polyak rate of the Q targets
  alpha_scale: summed     # alpha starts at 1 on the summed log-probability, not at 1/|A| (the thesis's per-actuator scale)
  input_scaled_init: false  # Eq. 4.2 is for the fall task's inputs of very different magnitude
train:
  steps_per_batch: 1      # the policy acts on the weights of the last update, as the textbook's loop does
direction:
  min_entropy: -1.0       # target entropy -1 per action dimension (-|A|, SAC's usual); honoured with env=gym
