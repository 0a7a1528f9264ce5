profile: cpu
seed: 8
embodiment:
  agent_radius_m: 0.18
  agent_height_m: 0.88
  camera_height_m: 0.88
  obstacle_min_height_m: 0.1
  forward_step_m: 0.25
  turn_angle_deg: 30.0
  success_distance_m: 1.0
  decision_interval: 25
sim:
  width: 160
  height: 120
  hfov_deg: 79.0
  camera_tilt_deg: 0.0
  depth_min_m: 0.5
  depth_max_m: 5.0
  nav_cell_m: 0.05
  rgb_noise: 0.03
  textures: true
  semantic_sensor: true
task:
  max_episode_steps: 500
  success_protocol: end
  allow_sliding: false
robot:
  seed: 0
  actuation:
    enabled: false
    multiplier: 0.5
    forward_translation_mean_m:
    - 0.017
    - 0.042
    forward_translation_var_m2:
    - 0.007
    - 0.023
    forward_rotation_mean_rad: 0.031
    forward_rotation_var_rad2: 0.026
    turn_translation_mean_m:
    - 0.001
    - 0.005
    turn_translation_var_m2:
    - 0.001
    - 0.004
    turn_rotation_mean_rad: 0.043
    turn_rotation_var_rad2: 0.017
  depth:
    enabled: false
    multiplier: 1.0
    disparity_constant: 35.13
    disparity_std: 0.027778
    disparity_step: 0.125
    pixel_jitter_std_px: 0.25
    dropout_border:
    - 0.025
    - 0.025
    - 0.0125
    - 0.05
  pose:
    enabled: false
    multiplier: 1.0
    forward_std:
    - 0.00273
    - 0.00231
    - 3.9e-05
    turn_left_std:
    - 0.00144
    - 0.00156
    - 0.001459
    turn_right_std:
    - 0.00149
    - 0.00153
    - 0.001456
perception:
  kind: learned
  weights: null
  maskrcnn_min_score: 0.9
  train:
    frames_per_house: 240
    val_frames_per_house: 120
    object_view_share: 0.6
    object_view_min_m: 0.5
    object_view_max_m: 5.0
    width: 0.75
    in_depth: true
    input_downsample: 1
    epochs: 20
    batch_size: 16
    lr: 0.002
    weight_decay: 0.0001
    class_weight_power: 0.5
    max_class_weight: 20.0
    dice_weight: 1.0
    crop_height: 96
    crop_width: 128
    flip: true
    color_jitter: 0.2
    threads: 1
    device: cpu
mapping:
  cell_m: 0.05
  global_cells: 560
  local_cells: 240
  num_categories: 6
  min_points_per_cell: 1
  category_min_score: 0.5
  map_range_m: null
  drop_nan_depth: false
  fill_max_gap_m: 0.3
  location_radius_cells: 1
  recenter_margin_cells: 40
  goal_channel: first
planner:
  stop_margin_m: 0.1
  stop_metric: geodesic
  goal_reached_m: 0.25
  steering: angle
  turn_cost_m: 0.01
  min_dilation_cells: 1
  use_window: true
  window_margin_m: 2.0
  window_keep_inside_m: 0.5
  full_map_before_fallback: true
  reuse_field: true
  reuse_tolerance_cells: 1.0
  stale_reuse_steps: 0
  fmm_order: 2
  collision_min_fraction: 0.2
  collision_depth_m: 0.15
  collision_width_m: null
  min_target_cells: 4
  min_target_frames: 2
  target_require_both: true
  target_erosion_cells: 0
  target_cluster: all
  target_evidence: auto
  target_hit_log_odds: 1.0
  target_miss_log_odds: 1.0
  target_log_odds_clamp: 6.0
  target_accept_log_odds: 4.0
  target_min_viewpoints: 3
  target_viewpoint_spacing_m: 0.5
  target_miss_range_m: 3.0
agent:
  max_steps: 500
  decision_cadence: early
  stop_only_at_target: true
  remember_bumps: true
  frontier_metric: geodesic
  frontier_min_distance_m: 1.0
  frontier_min_cells: 3
  frontier_visited_radius_m: 1.0
  device: cpu
semexp:
  input_size: 120
  hidden_size: 256
  feature_size: 256
  orientation_bins: 72
  orientation_embedding_dim: 8
  goal_embedding_dim: 8
  num_goals: 6
  log_std_init: 0.0
  goal_map_channel: true
  lr: 0.00025
  adam_eps: 1.0e-05
  clip_param: 0.2
  ppo_epochs: 4
  num_steps: 20
  num_minibatches: 1
  entropy_coef: 0.001
  value_loss_coef: 0.5
  max_grad_norm: 0.5
  gamma: 0.99
  gae_lambda: 0.95
  use_gae: false
  use_clipped_value_loss: true
  normalize_advantages: true
  obs_dtype: uint8
drq:
  lr_actor: 0.001
  lr_critic: 0.001
  lr_alpha: 0.001
  batch_size: 8
  gamma: 0.99
  tau_q: 0.01
  tau_enc: 0.05
  critic_target_update_freq: 1
  actor_update_freq: 1
  log_std_min: -20.0
  log_std_max: 2.0
  init_temperature: 0.1
  target_entropy: null
  feature_dim: 50
  hidden_dim: 1024
  conv_layers: 4
  conv_channels: 32
  first_stride: 2
  input_size: 60
  crop_size: 52
  shift_pad: 1
  augmentation: shift
  num_target_augs: 2
  num_q_augs: 2
  flip_prob: 0.1
  grayscale_prob: 0.1
  rotate_max_deg: 5.0
  replay_capacity: 40000
  replay_extra_frames: null
  replay_fractional_channels: []
  goal_map_channel: true
  reward_scale: 1.0
  reward_clip: null
  updates_per_decision: 1
  seed_decisions: 500
  learning_starts: 0
  actor_lag_rounds: 1
train:
  total_frames: 240000
  workers: 2
  processes: 0
  pool: auto
  train_split: train
  houses: 10
  houses_seed: 0
  reward_distance_coef: 0.1
  reward_explored_coef: 0.02
  reward_success_bonus: 0.0
  eval_split: val
  eval_every_frames: 30000
  eval_episodes_per_scene: 4
  eval_workers: 0
  checkpoint_every_frames: 20000
  save_replay: true
  stats_window: 20
  learner_threads: 1
  round_frames: 0
  device: cpu
experiment:
  ablation_frames: 120000
