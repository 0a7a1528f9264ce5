# Scaled to 2 CPU cores: 160x120 frames (SemExp also strides 640x480 by 4).
# Every deviation from `paper` is listed in the README.
seed: 0
# The paper's body, actions and success radius (objnav.embodiment defaults), as in `paper`;
# every stage takes them from this one section.
embodiment: {}
sim:
  width: 160
  height: 120
task:
  max_episode_steps: 500
robot: {}                   # an exact robot, as in `paper` (README, "A realistic robot")
perception:
  # Frames -> goal channels by the segmenter trained on renders of the train houses
  # (models/segmenter_cpu.pt, README "Perception"), in training and evaluation alike;
  # the oracle always reads ground truth. `gt` gives the ground-truth rows.
  kind: learned
agent:
  # Today's cadence, not the paper's fixed 25 steps (README, "Reproducing the paper": more
  # decisions per frame, no steps spent waiting at a reached goal); the paper's: `fixed`.
  decision_cadence: early
semexp:
  input_size: 120           # the 240 window max-pooled 2x (exact for binary maps)
  num_minibatches: 1
  # SemExp's schedule (lr 2.5e-5, one optimiser step per ~250 frames) was made for its 10M
  # frames; DrQ's for the paper's 1M. Rule, fixed from budgets before any run (README,
  # "Reproducing the paper"): fit SemExp's optimisation, lr x steps, into the paper's 1M
  # frames (10x the lr at its own steps per frame), then cut frames to the cpu budget as
  # DrQ's were (same steps per frame): lr = 2.5e-5 x 10M / 1M = 2.5e-4.
  lr: 2.5e-4
  goal_map_channel: true    # the same input help as DrQ (below); no seed decisions (on-policy)
drq:
  # The 240 window max-pooled to 60 and cropped to 52, stride 2 first (DrQ's): about 63 ms
  # of 1-thread CPU time per update (BENCHMARKS.md, "DrQ update"); the paper's sizes
  # (240 -> 208, stride 1) cost 6 s per update here.
  input_size: 60
  crop_size: 52
  first_stride: 2
  shift_pad: 1
  # Cheap inductive biases of SPEC section 3, fixed before any run (never tuned on val):
  # the target's own channel first, so one filter serves every goal; the first 500
  # decisions (about 5k frames) take random goals to fill the replay.
  goal_map_channel: true
  seed_decisions: 500
  # Each round acts with the weights of before the last round's updates: every stream
  # starts its next episode as soon as its own is in while the learner updates, instead
  # of waiting for the slowest stream and the updates (README "Training the long-term-goal
  # policy", BENCHMARKS.md "Training speed"). 0: 97c80ae's in-step schedule, bit for bit.
  actor_lag_rounds: 1
train:
  # About 2 hours on the 2-core VM with DrQ and SemExp training side by side (Table I)
  # and Table I's evaluations beside them: side by side DrQ ran at 31-78 frames/s and
  # SemExp at 40-105; alone 60-65 and 69-74 (BENCHMARKS.md, "Training speed" and
  # "Table I's runs, side by side").
  total_frames: 240000
  workers: 2
  houses: 10                # the paper trains on 10 train houses drawn at random
  eval_every_frames: 30000
  eval_episodes_per_scene: 4
  checkpoint_every_frames: 20000
experiment:
  # Tables II and III: every run at half Table I's budget, fixed before any run (README,
  # "Reproducing the paper": eight runs at 240k do not fit the machine's days).
  ablation_frames: 120000
