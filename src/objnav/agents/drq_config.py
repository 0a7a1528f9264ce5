"""Settings of the DrQ long-term-goal agent (paper Sec. III-C, Table I; SPEC section 3).

Defaults are the paper's values; the ``cpu`` profile overrides the input sizes and the
CPU-budget options. Every field is one named hyperparameter so a run's YAML says it all.
"""

from __future__ import annotations

from dataclasses import dataclass

AUGMENTATIONS = ("shift", "flip", "grayscale", "rotate", "none")
ACTION_DIM = 2  # the long-term goal: a point of the local map in [-1, 1]^2
ACTOR_LAGS = (0, 1)  # drq.actor_lag_rounds: in step with the learner, or one round behind


@dataclass
class DrqConfig:
    """DrQ (Kostrikov et al.) as the paper uses it; names follow Table I where it has one."""

    # --- Optimisation (Table I) ---
    lr_actor: float = 1e-3
    lr_critic: float = 1e-3
    # Table I gives no temperature rate; DrQ uses its actor/critic rate for it too.
    lr_alpha: float = 1e-3
    batch_size: int = 8
    gamma: float = 0.99
    tau_q: float = 0.01  # soft-update rate of the target Q heads
    tau_enc: float = 0.05  # soft-update rate of the target encoder (convs + FC + LayerNorm)
    # Algorithm 1 updates the target after every critic update and the actor every step
    # (DrQ's own code uses 2 for both).
    critic_target_update_freq: int = 1
    actor_update_freq: int = 1
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    init_temperature: float = 0.1
    # None: -|A| = -2 (SAC's heuristic, as DrQ).
    target_entropy: float | None = None

    # --- Networks (Sec. III-C "Encoder Network") ---
    feature_dim: int = 50
    hidden_dim: int = 1024
    conv_layers: int = 4
    conv_channels: int = 32
    first_stride: int = 1  # the paper: 1 everywhere; DrQ: 2 in the first layer

    # --- Input and augmentation (Sec. III-B) ---
    # The map is max-pooled to input_size x input_size before it is stored or augmented;
    # equal to the mapper's local window (240) means no pooling.
    input_size: int = 240
    crop_size: int = 208  # encoder input: random crop in training, centre crop when acting
    shift_pad: int = 4  # replicate-pad of the random shift
    augmentation: str = "shift"
    num_target_augs: int = 2  # K of equation (1)
    num_q_augs: int = 2  # M of equation (2)
    flip_prob: float = 0.1  # per axis, per sample
    grayscale_prob: float = 0.1  # per sample
    rotate_max_deg: float = 5.0

    # --- Replay (Table I) ---
    replay_capacity: int = 40000
    # Extra observation slots for episode-final observations (one per episode); None:
    # capacity // 20, one per episode of 20 decisions (500 steps / 25).
    replay_extra_frames: int | None = None
    # Policy-input channels stored as uint8 (value * 255) instead of one bit per cell.
    replay_fractional_channels: tuple[int, ...] = ()

    # --- Learning on a CPU budget (SPEC section 3); defaults are the paper's plain method ---
    goal_map_channel: bool = False  # mapper puts the target's own channel first
    reward_scale: float = 1.0
    reward_clip: float | None = None  # clip scaled rewards to [-c, c]; None: no clipping
    updates_per_decision: int = 1
    seed_decisions: int = 0  # first decisions take uniformly random goals
    learning_starts: int = 0  # updates begin at max(learning_starts, batch_size) transitions
    # Rounds the workers' actor lags behind the learner (objnav.train.schedule): 0, each
    # round acts with the weights that learnt every earlier round (a barrier per round);
    # 1, with those of before the last round's updates, so each stream starts its next
    # round as soon as its own is in, while the learner updates.
    actor_lag_rounds: int = 0

    def validate(self) -> None:
        positive_ints = {
            "batch_size": self.batch_size,
            "feature_dim": self.feature_dim,
            "hidden_dim": self.hidden_dim,
            "conv_layers": self.conv_layers,
            "conv_channels": self.conv_channels,
            "first_stride": self.first_stride,
            "input_size": self.input_size,
            "crop_size": self.crop_size,
            "num_target_augs": self.num_target_augs,
            "num_q_augs": self.num_q_augs,
            "replay_capacity": self.replay_capacity,
            "critic_target_update_freq": self.critic_target_update_freq,
            "actor_update_freq": self.actor_update_freq,
            "updates_per_decision": self.updates_per_decision,
        }
        for name, value in positive_ints.items():
            if value <= 0:
                raise ValueError(f"drq.{name} must be positive, got {value}")
        if self.augmentation not in AUGMENTATIONS:
            raise ValueError(f"drq.augmentation must be one of {AUGMENTATIONS}, got '{self.augmentation}'")
        if self.crop_size > self.input_size + 2 * self.shift_pad:
            raise ValueError("drq.crop_size must not exceed drq.input_size + 2 * drq.shift_pad")
        if self.augmentation != "shift" and self.crop_size > self.input_size:
            raise ValueError("drq.crop_size must not exceed drq.input_size (only 'shift' pads)")
        if (self.input_size - self.crop_size) % 2:
            raise ValueError("drq.input_size - drq.crop_size must be even (centre crop)")
        if self.conv_out_size() <= 0:
            raise ValueError("drq.crop_size is too small for the conv stack")
        if not self.log_std_min < self.log_std_max:
            raise ValueError("drq.log_std_min must be below drq.log_std_max")
        for name in ("tau_q", "tau_enc", "gamma", "flip_prob", "grayscale_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"drq.{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("lr_actor", "lr_critic", "lr_alpha", "init_temperature", "reward_scale"):
            if getattr(self, name) <= 0:
                raise ValueError(f"drq.{name} must be positive, got {getattr(self, name)}")
        if self.reward_clip is not None and self.reward_clip <= 0:
            raise ValueError("drq.reward_clip must be positive or null")
        if self.actor_lag_rounds not in ACTOR_LAGS:
            raise ValueError(f"drq.actor_lag_rounds must be one of {ACTOR_LAGS}, got {self.actor_lag_rounds}")
        if self.shift_pad < 0 or self.seed_decisions < 0 or self.learning_starts < 0:
            raise ValueError("drq.shift_pad, drq.seed_decisions, drq.learning_starts must be >= 0")
        if self.replay_extra_frames is not None and self.replay_extra_frames < 0:
            raise ValueError("drq.replay_extra_frames must be >= 0 or null")

    def conv_out_size(self) -> int:
        """Side of the conv trunk's output: 3x3 valid convs, the first with ``first_stride``."""
        side = (self.crop_size - 3) // self.first_stride + 1
        return side - 2 * (self.conv_layers - 1)

    @property
    def entropy_target(self) -> float:
        return -float(ACTION_DIM) if self.target_entropy is None else self.target_entropy
