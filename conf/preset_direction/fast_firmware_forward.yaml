# @package _global_
# preset=fast_firmware's forward part: fast_forward.yaml's learner, from the fast preset's forward
# controller, under firmware limits (none in the thesis; docs/experiments.md, "Forward: the 6 rad/s
# firmware fine-tune on three seeds", and its part "With a 2 rad/s band"). Seed 1 is controllers/forward (selected 0.062 of the
# validation falls at 120,000 steps, 0.092 of the unseen ones, E4 3.0, E5 2.56); seed 0 selected
# 0.066 (0.070 unseen, E5 2.0), seed 2 0.055 (0.059 unseen, E4 2.33, E5 2.0, a waist case). Without the band (speed_limit_band_radps 0), three seeds: 0.066-0.074
# selected, E5 2.0 in every case.
defaults:
  - fast_forward
  - _self_
env:
  falls:
    strength_curriculum_steps: 0   # the start controller has learned the whole ranges
  motor:
    soft_end_deg: 8.0              # firmware end stops 8 deg inside each range end
    speed_limit_radps: 6.0         # firmware speed limit, below E5's 7 rad/s
    speed_limit_band_radps: 2.0    # the drive with the motion fades to zero over 4-6 rad/s: the cut chatters past 7 rad/s on the light feet
agent:
  alpha_init: 0.08                 # a tenth-scale temperature: the start actor is already good
train:
  init_actor_from: controllers/curves/forward-v2-shipped-curriculum-mirror-s2
  actor_warmup_steps: 100000       # fresh critics learn the loaded actor's values first
  time_limit_min: 55
