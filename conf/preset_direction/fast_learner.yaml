# @package _global_
# The learner and reward the fast preset's forward, any, left and right parts share (each of
# fast_forward / fast_any / fast_left / fast_right.yaml composes it first): forward's part without
# its curriculum over fall strength, which was measured on forward falls alone. Against
# Table 1 it changes the learner to the textbook SAC of env=gym (issue 16): SAC v2 (target Q-nets,
# no state-value network), lr 3e-4 for the actor and 1e-3 for the critics, a replay buffer of 10^6
# transitions instead of 20,000, and the hand-written update (agent.loss=manual, the fused loss's
# gradients without autograd), on 2 x 128 networks; eight falls stepped together and one update per
# four steps, so the run spends its minutes on more falls (docs/experiments.md, "more falls per
# update"). Two things here are not in the thesis: the torso-tilt cost (a reward term) and the policy
# average (it changes only which policy is validated and shipped, not training). Validation falls,
# test cases and reports are 4.1.2's uniform ones, the distribution the controllers are judged on; the fall mixes
# that trained the v1 controller are off (env.falls.*_fraction, docs/experiments.md).
agent:
  loss: manual            # the fused SAC objectives with hand-written gradients (safefall/learning/manual_sac.py): 1.22x the steps of agent.loss=fused
  version: v2             # Haarnoja et al. 2018b: twin target Q-nets, no V (Table 1's v1: agent.version=v1)
  lr: 3.0e-4              # actor (Table 1: 1e-4 for every network)
  critic_lr: 1.0e-3       # Q-nets
  buffer_size: 1000000    # Table 1: 20,000
  hidden_units: 128       # 2 x 128: more updates per minute beat width on forward falls
  policy_average_tau: 5.0e-05  # validate and ship a Polyak average of the actor (time constant 20,000 updates)
train:
  updates_per_step: 0.25  # one update per four environment steps: 840,000 steps (4,200 falls) in 55 min, where 0.5 with 4 falls took 488,000
  time_limit_min: 55      # two runs side by side: 840,000-850,000 steps on the 2026-12-17 machine, 1.0-1.44 million on the faster 2026-12-21 one, 1.14 million on 2026-12-22's (controllers/forward: seed 2 there, with fast_forward.yaml's curriculum), 539,200 on the slower 2026-12-23 one
env:
  num_envs: 8             # falls stepped together (preset/fast.yaml: 4)
  reward:
    upright: 0.1          # -0.1 (1 - cos tilt) per control step ("U10")
