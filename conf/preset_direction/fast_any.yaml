# @package _global_
# The fast preset's any-direction specialisation (composed after preset/fast.yaml when
# direction=any; see conf/config.yaml): the forward part's learner and reward (fast_learner.yaml, without forward's strength curriculum) with issue 18's longer
# time limit. Forward's configuration rather than backward's because it takes twice the steps per
# minute, and one policy for the whole circle has four directions' worth of falls to learn.
# Validation draws its 256 falls over the full circle. The first two seeds (controllers/curves/any-v2/)
# ran before forward's part moved to the manual update with 8 falls and 0.25 updates per step:
# their configs are beside their curves. Seed 0 of this configuration without the mirror: controllers/curves/any-v2/e8-seed0/
# (1,460,800 steps in 105 min; 0.39 of unseen uniform falls, locked 0.72).
# It keeps forward's 30 Hz action filter: backward's 4.8 Hz on seed 0 did worse (0.46 of unseen falls,
# controllers/curves/any-v2/lowpass4.8-seed0/).
# Without the mirror, neither a head-contact cost (env.reward.head_contact=2: 0.37 of unseen falls, level) nor a
# forward-then-any curriculum (train.init_from: 0.57) beat it on seed 0 (docs/experiments.md).
# A residual on the locked hold (env.hold_residual=1) stayed near locked on seed 0 (0.62 of the
# validation falls at 1,040k steps against 0.43 without it; stopped at 58 minutes).
# A third of it (env.hold_residual=0.3) on this preset, 120 minutes, seeds 0 and 1: 0.50 / 0.53 of unseen falls
# against the mirror seeds' 0.28 / 0.35, sweep 0.62 / 0.63 (locked 0.65), no better than locked sideways, backward's cases as
# locked's (controllers/curves/any-v2/hold-residual-0.3-seed*/).
# Handing the falls sensed within 37.5 deg of left or right to locked's hold (controller.lock_directions=[left,right],
# two fresh seeds of this preset, 1,521,600 steps): 36-case head hits 20 / 19 -> 8, but unseen falls 0.39 / 0.41 -> 0.49 / 0.47
# (controllers/curves/any-v2/lock-sideways-seed*/); not adopted.
# Mirror-symmetry augmentation (train.mirror_fraction=0.5, half of every minibatch reflected through the
# pilot's sagittal plane) is on: its three seeds read 0.28 / 0.35 / 0.31 of unseen falls against this
# configuration's 0.39 / 0.42 without it (seeds 0 / 1; controllers/curves/any-v2/mirror0.5-seed*/, e8-seed*/).
# Forward's strength curriculum (fast_forward.yaml: 300,000 steps from 0.25) on this preset, seeds 0 and 1:
# 0.38 / 0.36 of unseen falls and 0.50 / 0.61 of the sweep, against the mirror seeds' 0.28-0.35 and
# 0.42-0.55 (controllers/curves/any-v2/curriculum-300k-seed*/); not adopted.
defaults:
  - fast_learner
  - _self_
train:
  time_limit_min: 105     # issue 18 allows 120 per seed on this machine, two runs side by side
  mirror_fraction: 0.5    # not in the thesis (safefall/simulation/symmetry.py); 0 trains without it
