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
  # About 2 hours on the 2-core VM: DrQ trained at 60-65 frames/s there (BENCHMARKS.md,
  # "Training speed"), 300k frames = 80 min of rounds + 10 evaluations + a 25% margin
  # for policies that take more decisions (one DrQ update each).
  total_frames: 300000
  workers: 2
  houses: 10                # the paper trains on 10 train houses drawn at random
  eval_every_frames: 30000
  eval_episodes_per_scene: 4
  checkpoint_every_frames: 20000
