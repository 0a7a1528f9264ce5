"""What the noise tests share: the LoCoBot robot overlay and the step and turn it is commanded."""

from __future__ import annotations

import math
from pathlib import Path

from objnav.train.config import load_config

LOCOBOT = load_config("cpu", Path(__file__).parents[1] / "src/objnav/configs/robot_locobot.yaml").robot
STEP_M, TURN_RAD = 0.25, math.radians(30.0)
