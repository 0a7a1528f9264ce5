"""Settings of the SemExp baseline: its global-policy network and its PPO learner.

Defaults are SemExp's (Chaplot et al. 2020, its released ``arguments.py``) so that the
``paper`` profile needs no overrides; the ``cpu`` profile shrinks ``input_size`` only.
Where SemExp's code and the lead's brief disagree, the choice is written next to the field.
"""

from __future__ import annotations

from dataclasses import dataclass

from objnav.sim.categories import NUM_GOALS

# Network (SemExp's Goal-Oriented Semantic Policy).
INPUT_SIZE = 240  # the 240x240 local window at 5 cm
HIDDEN_SIZE = 256  # SemExp's --global_hidden_size (the class default of 512 is overridden)
FEATURE_SIZE = 256  # second fully connected layer, fixed in SemExp
ORIENTATION_BINS = 72  # 5 degree bins
EMBEDDING_DIM = 8  # orientation and goal embeddings
MIN_INPUT_SIZE = 16  # four 2x max-pools must leave at least one cell

# PPO (SemExp's arguments.py).
SEMEXP_TRAIN_FRAMES = 10_000_000  # the frames SemExp's schedule below was made for
LEARNING_RATE = 2.5e-5
ADAM_EPS = 1e-5
CLIP_PARAM = 0.2
PPO_EPOCHS = 4
NUM_STEPS = 20  # global decisions per rollout (--num_global_steps)
ENTROPY_COEF = 0.001
VALUE_LOSS_COEF = 0.5
MAX_GRAD_NORM = 0.5
GAMMA = 0.99
GAE_LAMBDA = 0.95
# 0 means SemExp's "auto": max(num_envs // 2, 1) minibatches per epoch.
AUTO_MINIBATCHES = 0
OBS_DTYPES = ("uint8", "float16", "float32")


@dataclass
class SemExpConfig:
    """Every hyperparameter of the SemExp global policy and its PPO update (SPEC section 3)."""

    # --- network -------------------------------------------------------------------
    # Side of the square map the conv stack sees; a larger map is reduced to it by
    # adaptive max pooling (max keeps a binary obstacle/explored/object cell visible).
    input_size: int = INPUT_SIZE
    hidden_size: int = HIDDEN_SIZE
    feature_size: int = FEATURE_SIZE
    orientation_bins: int = ORIENTATION_BINS
    orientation_embedding_dim: int = EMBEDDING_DIM
    goal_embedding_dim: int = EMBEDDING_DIM
    num_goals: int = NUM_GOALS
    # State-independent log standard deviation of the 2-D Gaussian; 0 gives std 1 before
    # the sigmoid, which spreads first goals over the whole window (SemExp: zeros).
    log_std_init: float = 0.0

    # The target's own map channel first in the policy input (as ``drq.goal_map_channel``;
    # SemExp: off, the goal enters through its embedding only).
    goal_map_channel: bool = False

    # --- PPO -----------------------------------------------------------------------
    lr: float = LEARNING_RATE
    adam_eps: float = ADAM_EPS
    clip_param: float = CLIP_PARAM
    ppo_epochs: int = PPO_EPOCHS
    num_steps: int = NUM_STEPS
    # Minibatches per epoch; 0 = SemExp's auto rule max(num_envs // 2, 1).
    num_minibatches: int = AUTO_MINIBATCHES
    entropy_coef: float = ENTROPY_COEF
    value_loss_coef: float = VALUE_LOSS_COEF
    max_grad_norm: float = MAX_GRAD_NORM
    gamma: float = GAMMA
    gae_lambda: float = GAE_LAMBDA
    # SemExp's flag defaults to off (plain discounted returns bootstrapped from V).
    use_gae: bool = False
    # SemExp (after ikostrikov's PPO) clips the value change by clip_param as well.
    use_clipped_value_loss: bool = True
    normalize_advantages: bool = True
    # How rollout maps are kept: uint8 stores [0, 1] in 1/255 steps (exact for binary
    # channels, a quarter of float32's memory).
    obs_dtype: str = "uint8"

    def validate(self) -> None:
        if self.input_size < MIN_INPUT_SIZE:
            raise ValueError(f"semexp.input_size must be at least {MIN_INPUT_SIZE}, got {self.input_size}")
        for name in ("hidden_size", "feature_size", "orientation_bins", "orientation_embedding_dim",
                     "goal_embedding_dim", "num_goals", "ppo_epochs", "num_steps"):
            if getattr(self, name) <= 0:
                raise ValueError(f"semexp.{name} must be positive, got {getattr(self, name)}")
        if self.num_minibatches < 0:
            raise ValueError(f"semexp.num_minibatches must be >= 0 (0 = auto), got {self.num_minibatches}")
        if self.lr <= 0 or self.adam_eps <= 0:
            raise ValueError("semexp.lr and semexp.adam_eps must be positive")
        if not 0.0 < self.clip_param < 1.0:
            raise ValueError(f"semexp.clip_param must be in (0, 1), got {self.clip_param}")
        if not 0.0 <= self.gamma <= 1.0 or not 0.0 <= self.gae_lambda <= 1.0:
            raise ValueError("semexp.gamma and semexp.gae_lambda must be in [0, 1]")
        if self.max_grad_norm <= 0:
            raise ValueError(f"semexp.max_grad_norm must be positive, got {self.max_grad_norm}")
        if self.entropy_coef < 0 or self.value_loss_coef < 0:
            raise ValueError("semexp.entropy_coef and semexp.value_loss_coef must be >= 0")
        if self.obs_dtype not in OBS_DTYPES:
            raise ValueError(f"semexp.obs_dtype must be one of {OBS_DTYPES}, got '{self.obs_dtype}'")

    def minibatches_for(self, num_envs: int) -> int:
        """Minibatches per epoch for ``num_envs`` environments (resolves the auto rule)."""
        if self.num_minibatches == AUTO_MINIBATCHES:
            return max(num_envs // 2, 1)
        return self.num_minibatches
