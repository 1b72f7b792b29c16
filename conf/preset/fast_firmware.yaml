# @package _global_
# The fast preset with firmware limits (issue 17; forward only): what trained controllers/forward
# since 2026-12-24. It fine-tunes the controller the fast preset trained
# (controllers/curves/forward-v2-shipped-curriculum-mirror-s2: preset=fast direction=forward seed=2)
# under firmware end stops and a speed limit (env.motor, safefall/simulation/actuation.py), 55 more
# minutes. Its forward part is conf/preset_direction/fast_firmware_forward.yaml; safefall.config
# refuses it for other directions, which have no controller to start from.
defaults:
  - fast
  - _self_
