# @package _global_
# The fast preset's forward specialisation (composed after preset/fast.yaml when direction=forward;
# see conf/config.yaml): what trained controllers/forward on the corrected simulation. The shared
# learner and reward of fast_learner.yaml (the textbook SAC v2 of issue 16, hand-written gradients,
# 2 x 128, 8 falls, one update per four steps, the torso-tilt cost, the policy average), plus a
# curriculum over fall strength, not in the thesis: training falls start in the bottom quarter of
# 4.1.2's tilt, speed and angular speed ranges and reach the whole ranges at 300,000 steps.
# Validation falls, test cases and reports keep 4.1.2's whole ranges. Since 2026-12-22, also as
# backward: half of every minibatch mirrored through the sagittal plane, and the mirror-averaged
# policy validated, selected and shipped.
defaults:
  - fast_learner
  - _self_
env:
  falls:
    strength_curriculum_steps: 300000  # not in the thesis: unseen uniform falls 0.21 / 0.28 / 0.12 over three seeds, against 0.20-0.34 of seven runs without (docs/experiments.md, "prioritised replay, and a curriculum")
    strength_curriculum_start: 0.25    # the share of each strength range drawn at step 0
train:
  mirror_fraction: 0.5   # not in the thesis: with the curriculum, validation 0.113 / 0.082 / 0.059 and unseen 0.12 / 0.12 / 0.10 mirror-averaged over three seeds, against 0.18 / 0.24 / 0.11 and 0.15 / 0.26 / 0.09 without (docs/experiments.md, "the curriculum with the mirror")
  mirror_average: true   # not in the thesis: validate, select and ship the mirror-averaged policy
