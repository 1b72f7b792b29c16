# @package _global_
# The thesis's run: Table 1 (the defaults) for as many steps as it trained (874,400 forward,
# 1,714,400 backward). About 3.5-8 hours on two CPU cores: it checkpoints; resume with resume=true.
train:
  steps: ${direction.thesis_steps}
  checkpoint_every_steps: 20000
  log_every_steps: 10000
