# The paper's settings (Gireesh et al., "Object Goal Navigation using DrQ"): 640x480 RGB-D.
seed: 0
# The paper's body, actions and success radius (objnav.embodiment defaults); every stage
# takes them from this one section.
embodiment: {}
sim:
  width: 640
  height: 480
task:
  max_episode_steps: 500
robot: {}                   # an exact robot, as in the paper (README, "A realistic robot")
perception:
  # The paper's agents see a detector's output (Mask R-CNN); ours a segmenter trained at
  # the profile's 640x480: objnav perception train --profile paper --out models/segmenter_paper.pt
  kind: learned
  weights: models/segmenter_paper.pt
agent:
  decision_cadence: fixed   # a new long-term goal exactly every 25 steps, the paper's MDP
semexp:
  input_size: 240
  num_minibatches: 0        # SemExp's rule: max(num_envs // 2, 1)
drq: {}                     # Table I and Sec. III-C: 240 -> 208, stride 1, hidden 1024
train:
  total_frames: 1000000     # the paper's 1M frames per run
  workers: 2
  houses: 10                # 10 train houses drawn at random (Table II: five draws)
  eval_every_frames: 100000
  eval_episodes_per_scene: 10
  checkpoint_every_frames: 50000
  save_replay: false        # 40000 transitions of 240 x 240 maps: about 4 GB per save
