env:
  kind: fall
  num_envs: 8
  control_hz: 100.0
  substeps: 2
  episode_s: 2.0
  lowpass_cutoff_hz: 4.8
  randomise_mass: true
  input_noise: 0.0
  probe_steps: 100000
  probe_envs: 64
  contact_force_threshold_n: 1.0
  observe_arms: false
  actuation_delay_ms: 0.0
  output_noise: 0.0
  hold_residual: 0.0
  rest_hold: false
  rest_hold_speed_mps: 0.1
  rest_hold_fallen_mps: 1.0
  rest_hold_dwell_s: 0.0
  rest_hold_rate_radps: null
  rest_hold_min_tilt_deg: null
  lock_directions: []
  lock_halfwidth_deg: 37.5
  motor:
    envelope: true
    no_load_speed_radps: 10.0
    speed_limit_radps: 6.0
    soft_end_deg: 8.0
    soft_end_deg_by_joint:
      hip_x: null
      hip_y: null
      knee: null
      ankle_y: null
    limit_stiffness_nm_per_rad: 1000.0
    limit_damping_nms_per_rad: 10.0
    speed_limit_band_radps: 2.0
    implicit_brake: false
  setpoint:
    enabled: false
    margin_deg: 5.0
    stiffness_nm_per_rad: 300.0
    damping_nms_per_rad: 30.0
    max_rate_radps: null
    relative: false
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
    strength_curriculum_steps: 0
    strength_curriculum_start: 0.25
  reward:
    impact: 3.0e-06
    energy: 2.0
    head: 0.2
    actuation: 0.005
    head_height_m: 0.3
    upright: 0.0
    head_contact: 0.0
    range_end: 0.0
    range_end_margin_deg: 1.0
    joint_speed: 0.0
    joint_speed_above_radps: 0.0
    joint_speed_with_firmware: false
    action_rate: 0.0
    torso_contact: 0.0
    trunk_rotation: 0.0
direction:
  name: backward
  min_entropy: -0.5
  thesis_steps: 1714400
controller:
  name: locked
  stiffness: 75.0
  damping: 2.5
  mirror_average: null
  rest_hold: null
  lock_directions: null
  lock_halfwidth_deg: null
  route: null
  route_halfwidth_deg: null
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
  loss: fused
  crossq_renorm_warmup: 100000
  adam_beta1: 0.9
  update_order: joint
  compile: false
  policy_average_tau: 5.0e-05
  critic_layer_norm: false
  caps_temporal: 0.05
  caps_spatial: 0.05
  caps_sigma: 0.02
  lr_decay_steps: 300000
  lr_decay_to: 0.1
  priority_alpha: 0.0
  priority_beta: 0.4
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
  mirror_fraction: 0.5
  mirror_average: true
  init_from: null
  init_actor_from: null
  actor_warmup_steps: 0
  firmware_from_steps: 200000
  probe_cache_dir: null
  progress: false
wandb:
  mode: disabled
  project: safefall
  entity: null
  group: null
  tags: []
seed: 0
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
