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
drq:
  # The 240 window max-pooled to 60 and cropped to 52, stride 2 first (DrQ's): about 63 ms
  # of 1-thread CPU time per update (BENCHMARKS.md, "DrQ update"); the paper's sizes
  # (240 -> 208, stride 1) cost 6 s per update here.
  input_size: 60
  crop_size: 52
  first_stride: 2
  shift_pad: 1
train:
  total_frames: 200000      # about 2 hours on 2 cores (BENCHMARKS.md, "Training speed")
  workers: 2
  houses: 10                # the paper trains on 10 train houses drawn at random
  eval_every_frames: 20000
  eval_episodes_per_scene: 4
  checkpoint_every_frames: 10000
