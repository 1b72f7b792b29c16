# @package _global_
# The fast preset's right specialisation (composed after preset/fast.yaml when direction=right; see
# conf/config.yaml): the forward part's learner and reward (fast_learner.yaml, without forward's strength curriculum) unchanged, for a directional sideways
# controller (issue 18: does a controller trained on right falls alone beat locked, and the
# any-direction controller, on its own cases?). Forward's rather than backward's because the
# direction's entropy target is forward's (conf/direction/right.yaml) and it takes twice the steps per
# minute. 55 minutes, two runs side by side, as the directional controllers of issue 17.
defaults:
  - fast_learner
  - _self_
