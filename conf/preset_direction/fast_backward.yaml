# @package _global_
# The fast preset's backward specialisation (composed after preset/fast.yaml when direction=backward;
# see conf/config.yaml): what trained controllers/backward on the corrected simulation. Against
# Table 1 it changes the learner to the textbook SAC of env=gym (issue 16): SAC v2 (target Q-nets,
# no state-value network), lr 3e-4 for the actor and 1e-3 for the critics, a replay buffer of 10^6
# transitions instead of 20,000 (Table 1's small buffer is section 4.1.1's choice), and the fused
# loss. Measured on seed 0 side by side with Table 1's learner: 0.13 against 0.41 on the 256
# uniform validation falls after 55 minutes, 0 against 4 of 9 test-case head hits
# (docs/experiments.md, "Backward on the corrected simulation").
agent:
  loss: fused             # the same SAC objectives as one LossModule (safefall/learning/fused_sac.py)
  version: v2             # Haarnoja et al. 2018b: twin target Q-nets, no V (Table 1's v1: agent.version=v1)
  lr: 3.0e-4              # actor (Table 1: 1e-4 for every network)
  critic_lr: 1.0e-3       # Q-nets
  buffer_size: 1000000    # Table 1: 20,000
train:
  time_limit_min: 55      # 226,000-234,000 steps on this machine, two runs side by side
