# @package _global_
# The fast preset's any-direction specialisation (composed after preset/fast.yaml when
# direction=any; see conf/config.yaml): the forward part (fast_forward.yaml) with issue 18's longer
# time limit. Forward's configuration rather than backward's because it takes twice the steps per
# minute, and one policy for the whole circle has four directions' worth of falls to learn.
# Validation draws its 256 falls over the full circle.
defaults:
  - fast_forward
  - _self_
train:
  time_limit_min: 105     # issue 18 allows 120 per seed on this machine, two runs side by side
