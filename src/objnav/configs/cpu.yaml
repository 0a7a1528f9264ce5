# Scaled to 2 CPU cores: 160x120 frames (SemExp also strides 640x480 by 4).
# Every deviation from `paper` is listed in the README.
seed: 0
sim:
  width: 160
  height: 120
task:
  max_episode_steps: 500
semexp:
  input_size: 120           # the 240 window max-pooled 2x (exact for binary maps)
  num_minibatches: 1
