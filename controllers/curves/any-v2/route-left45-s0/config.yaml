# The fall state machine measured on 2026-12-24 (docs/experiments.md): controllers/any's policy and config
# with the falls sensed within 45 deg of left routed to the sideways controller left-v2/left45-curriculum-s0-2026-12-24
# and those within 45 deg of right to its mirror image. Copy controllers/any/policy.pt here to run it.
env:
  kind: fall
  num_envs: 8
  control_hz: 100.0
  substeps: 2
  episode_s: 2.0
  lowpass_cutoff_hz: 30.0
  randomise_mass: true
  input_noise: 0.0
  probe_steps: 100000
  probe_envs: 64
  contact_force_threshold_n: 1.0
  observe_arms: false
  actuation_delay_ms: 0.0
  output_noise: 0.0
  motor:
    envelope: true
    no_load_speed_radps: 10.0
  physics:
    solver_iterations: 50
    contact_solref:
    - 0.015
    - 1.0
    contact_solimp:
    - 0.9
    - 0.99
    - 0.003
    - 0.5
    - 2.0
    limit_solref:
    - 0.005
    - 1.0
    limit_solimp:
    - 0.95
    - 0.99
    - 0.001
    - 0.5
    - 2.0
    cocontraction_stiffness: 75.0
    cocontraction_damping: 2.5
  falls:
    direction_halfwidth_deg: 15.0
    tilt_deg:
    - 5.0
    - 15.0
    velocity_mps:
    - 0.3
    - 0.5
    angular_velocity_radps:
    - 0.6
    - 1.0
    mass_kg:
    - 70.0
    - 90.0
    jitter: 0.01
    pelvis_height_m: 0.87
    arms_back_fraction: 0.0
    strength_diagonal_fraction: 0.0
    named_arms_fraction: 0.0
    named_arms_jitter_deg: 10.0
  reward:
    impact: 3.0e-06
    energy: 2.0
    head: 0.2
    actuation: 0.005
    head_height_m: 0.3
    upright: 0.1
    head_contact: 0.0
direction:
  name: any
  min_entropy: 0.0
  thesis_steps: 874400
controller:
  name: policy
  mirror_average: true
  stiffness: 75.0
  damping: 2.5
  route:
    left: ../../left-v2/left45-curriculum-s0-2026-12-24
    right: mirror:../../left-v2/left45-curriculum-s0-2026-12-24
  route_halfwidth_deg: 45.0
task:
  name: train
  control_hz: 1000.0
  substeps: 1
  series_hz: 100.0
agent:
  hidden_layers: 2
  hidden_units: 128
  version: v2
  lr: 0.0003
  critic_lr: 0.001
  alpha_lr: 0.0003
  alpha_init: 1.0
  alpha_scale: per_actuator
  gamma: 0.99
  tau: 0.01
  buffer_size: 1000000
  batch_size: 256
  rewrite: true
  rewrite_lambda: 0.98
  rewrite_horizon: 20
  n_step: 1
  input_scaled_init: true
  normalise_inputs: false
  loss: manual
  update_order: joint
  compile: false
  policy_average_tau: 5.0e-05
  critic_layer_norm: false
  caps_temporal: 0.0
  caps_spatial: 0.0
  caps_sigma: 0.02
train:
  steps: 3000000
  time_limit_min: 55.0
  init_random_steps: 1000
  steps_per_batch: 10
  updates_per_step: 0.25
  log_every_steps: 20000
  checkpoint_every_steps: 80000
  metrics_window: 100
  evaluate_at_end: true
  validate_every_steps: 40000
  validation_falls: 256
  validation_hz: null
  validation_seed: 20240
  eval_episodes: 10
  demos: null
  demo_fraction: 0.5
  probe_cache_dir: null
  progress: false
wandb:
  mode: disabled
  project: safefall
  entity: null
  group: null
  tags: []
seed: 1
device: cpu
threads: 1
resume: false
checkpoint: null
cases: null
baseline: locked
rubric:
  e1_slowed: 1.0
  e1_slightly: 1.5
  e3_margin_m: 0.3
  e4_cutoff_hz: 10.0
  e4_amplitude_deg: 0.5
  e4_share: 0.25
  e4_ring_s: 0.3
  e4_end_stop_deg: 1.0
  rest_speed_mps: 0.1
  e5_near_limit_deg: 5.0
  e5_beyond_deg: 2.0
  e5_near_share: 0.05
  e5_gradual_radps: 7.0
  e5_fast_radps: 17.5
generalise:
  step_deg: 5.0
  strengths: 8
  tilt_deg:
  - 2.5
  - 2.5
  velocity_mps:
  - 0.25
  - 0.05
  angular_velocity_radps:
  - 0.5
  - 0.1
  arm_poses:
  - mid
  - side
  - back
  mass_kg: 80.0
  batch: 0
  workers: 0
  baseline: true
noise:
  draws: 20
  fraction: 0.02
render:
  case: T0
  fps: 50.0
  width: 480
  height: 360
  camera: side
  filmstrip_s:
  - 0.0
  - 0.2
  - 0.4
  - 0.6
  - 0.8
  - 1.2
summary_dir: null
