# A realistic robot, merged over a profile: objnav eval ... --config src/objnav/configs/robot_locobot.yaml
# (README, "A realistic robot"). The values are the defaults of objnav.task.robot_config,
# each with its source there:
# - actuation: habitat-sim's PyRobot model, LoCoBot / Proportional, noise_multiplier 0.5
#   (the Habitat Challenge 2020 PointNav robot);
# - depth: habitat-sim's RedwoodDepthNoiseModel (disparity noise, quantisation, jitter,
#   the Redwood table's invalid border as dropouts);
# - pose: Active Neural SLAM's LoCoBot odometry noise, integrated, so the pose drifts.
robot:
  actuation:
    enabled: true
  depth:
    enabled: true
  pose:
    enabled: true
