# @package _global_
# The fast preset's backward specialisation (composed after preset/fast.yaml when direction=backward;
# see conf/config.yaml): what trained controllers/backward on the corrected simulation. Against
# Table 1 it changes the learner to the textbook SAC of env=gym (issue 16): SAC v2 (target Q-nets,
# no state-value network), lr 3e-4 for the actor and 1e-3 for the critics, a replay buffer of 10^6
# transitions instead of 20,000 (Table 1's small buffer is section 4.1.1's choice), and the
# hand-written update (agent.loss=manual, the fused loss's gradients without autograd), on 2 x 128
# networks; eight falls stepped together at preset/fast.yaml's one update per four steps, and a
# Polyak average of the actor is what is validated and shipped. That is the forward preset's
# learner without its torso-tilt cost. Measured over three seeds against the fused loss with four
# falls and 2 x 256 networks: 0.06 / 0.02 / 0.05 against 0.13 / 0.19 / 0.20 on the 256 uniform
# validation falls after 55 minutes, 0 of 9 test-case head hits in every seed (docs/experiments.md,
# "Backward: the forward preset's learner"). It filters the actions at the thesis's code's 4.8 Hz
# (the text's 30 Hz is env/fall.yaml's default): over three seeds 0.027 / 0.031 / 0.027 on the
# validation falls against 30 Hz's 0.062 / 0.023 / 0.051, judged E4 2.1 / 1.8 / 2.4 against
# 1.7 / 1.3 / 2.0 (docs/experiments.md, "Backward: the 4.8 Hz filter, three seeds").
# Slower (3 Hz) it shook more on seed 2 (3.01 s against 1.80 s judged over the nine cases, E4 2.0 against 2.4).
# Trained again after the reproducibility fix (ff2a4c2), seeds 0 / 1 / 2: 0.031 / 0.105 / 0.039 of the
# validation falls, 0 of 9 head hits each, E4 2.3 / 1.6 / 1.8; seed 0 is controllers/backward
# (docs/experiments.md, "Backward retrained after the reproducibility fix").
agent:
  loss: manual            # the fused SAC objectives with hand-written gradients (safefall/learning/manual_sac.py)
  version: v2             # Haarnoja et al. 2018b: twin target Q-nets, no V (Table 1's v1: agent.version=v1)
  lr: 3.0e-4              # actor (Table 1: 1e-4 for every network)
  critic_lr: 1.0e-3       # Q-nets
  buffer_size: 1000000    # Table 1: 20,000
  hidden_units: 128       # 2 x 128 with the policy average against 2 x 256 without, seed 0: 0.06 against 0.09 on 512 unseen falls
  policy_average_tau: 5.0e-05  # validate and ship a Polyak average of the actor (time constant 20,000 updates)
train:
  time_limit_min: 55      # about 975,000 steps on this machine, two runs side by side
env:
  num_envs: 8             # falls stepped together (preset/fast.yaml: 4)
  lowpass_cutoff_hz: 4.8  # the action filter of the thesis's code (its text, section 4.1.2: 30 Hz)
