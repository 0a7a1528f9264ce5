# The paper's settings (Gireesh et al., "Object Goal Navigation using DrQ"): 640x480 RGB-D.
seed: 0
sim:
  width: 640
  height: 480
task:
  max_episode_steps: 500
semexp:
  input_size: 240
  num_minibatches: 0        # SemExp's rule: max(num_envs // 2, 1)
