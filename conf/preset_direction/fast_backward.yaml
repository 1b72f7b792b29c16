# @package _global_
# The fast preset's backward specialisation (composed after preset/fast.yaml when direction=backward;
# see conf/config.yaml): what trained controllers/backward on the corrected simulation. Against
# Table 1 it changes the learner to the textbook SAC of env=gym (issue 16): SAC v2 (target Q-nets,
# no state-value network), lr 3e-4 for the actor and 1e-3 for the critics, a replay buffer of 10^6
# transitions instead of 20,000 (Table 1's small buffer is section 4.1.1's choice), on 2 x 128
# networks; eight falls stepped together at preset/fast.yaml's one update per four steps, and a
# Polyak average of the actor is what is validated and shipped (docs/experiments.md, "Backward: the
# forward preset's learner"). It filters the actions at the thesis's code's 4.8 Hz (the text's 30 Hz
# is env/fall.yaml's default; docs/experiments.md, "Backward: the 4.8 Hz filter, three seeds").
# Three things not in the thesis were added on 2026-12-20 (docs/experiments.md, "Backward: CAPS at
# 0.1 / 0.1"): half of every minibatch is mirrored through the pilot's sagittal plane, the policy
# averaged with its mirror image is what is validated, selected and shipped, and CAPS smoothness
# (Mysore et al. 2021) charges changes of the mean action. CAPS needs the autograd loss
# (agent.loss=fused: the same update as agent.loss=manual to float rounding, fewer steps per minute).
# Without CAPS the ankles swing end to end through the fall (E4 1.4-1.7 per seed, the policy alone);
# at 0.3 / 0.3 the shaking stops but the head's centre comes down to about 0.27 m (E3 2.0-2.2);
# at 0.1 / 0.1 it stays at about 0.4 m but every seed drifts after its best checkpoint.
# Since 2026-12-20 (docs/experiments.md, "Backward: CAPS 0.05 with the rates decayed over 300,000
# steps"): CAPS at 0.05 / 0.05, and the actor's and critics' learning rates decayed linearly to a
# tenth over the first 300,000 steps (not in the thesis): every seed then ends within 0.016 of its
# best validation rate, and the head's centre stays at 0.51-0.59 m. Seed 1 is controllers/backward.
agent:
  loss: fused             # the SAC objectives through autograd (safefall/learning/fused_sac.py); CAPS needs it (agent.loss=manual: no CAPS)
  caps_temporal: 0.05     # not in the thesis: CAPS temporal smoothness of the mean action (Mysore et al. 2021)
  caps_spatial: 0.05      # not in the thesis: CAPS spatial smoothness
  lr_decay_steps: 300000  # not in the thesis: lr and critic_lr fall linearly to lr_decay_to (0.1) of themselves by 300,000 steps, then stay
  version: v2             # Haarnoja et al. 2018b: twin target Q-nets, no V (Table 1's v1: agent.version=v1)
  lr: 3.0e-4              # actor (Table 1: 1e-4 for every network)
  critic_lr: 1.0e-3       # Q-nets
  buffer_size: 1000000    # Table 1: 20,000
  hidden_units: 128       # 2 x 128 with the policy average against 2 x 256 without, seed 0: 0.06 against 0.09 on 512 unseen falls
  policy_average_tau: 5.0e-05  # validate and ship a Polyak average of the actor (time constant 20,000 updates)
train:
  time_limit_min: 55      # 650,000-840,000 steps on this machine, two runs side by side
  mirror_fraction: 0.5    # not in the thesis: half of every minibatch mirrored through the sagittal plane
  mirror_average: true    # not in the thesis: validate, select and ship the mirror-averaged policy
env:
  num_envs: 8             # falls stepped together (preset/fast.yaml: 4)
  lowpass_cutoff_hz: 4.8  # the action filter of the thesis's code (its text, section 4.1.2: 30 Hz)
