"""What one DrQ update reports (:meth:`objnav.agents.drq.DrqAgent.update`): typed, so the
trainer maps each field to its metrics column by name (a renamed field fails at once)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CriticUpdate:
    """One critic step (equations (1) and (2)): means over the batch and its M views."""

    loss: float  # J_Q of equation (2): the two heads' mean squared errors, added
    q1: float  # Q_1(f(s_i, v_im), a_i, g_i)
    q2: float  # Q_2(f(s_i, v_im), a_i, g_i)
    target: float  # y_i of equation (1), with the shaped reward


@dataclass(frozen=True)
class ActorUpdate:
    """One SAC actor and temperature step: means over the batch."""

    loss: float  # J_pi = alpha log pi(a | s) - min_j Q_j(s, a)
    entropy: float  # -log pi(a | s), a ~ pi: the policy's entropy estimate
    alpha_loss: float  # J_alpha = alpha (-log pi(a | s) - target_entropy)
    alpha: float  # the temperature after the step


@dataclass(frozen=True)
class DrqUpdate:
    """One step of Algorithm 1: a critic step, and an actor step every ``actor_update_freq``."""

    batch_reward: float  # mean unshaped reward of the replay batch
    critic: CriticUpdate
    actor: ActorUpdate | None  # None on the critic steps in between
