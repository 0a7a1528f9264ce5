"""The modular agent (paper Fig. 1): perception -> semantic map -> long-term goal -> FMM -> action.

Per step: the segmenter's category channels and the depth frame go into the
:class:`SemanticMapper` (a batch of one; the map state is batched); the frame's own target
detections go into the target tracker (goal denoising: :class:`TargetTracker` for ground
truth, the log-odds :class:`EvidenceTracker` for a learned segmenter, which also gets the
cells the frame saw without a detection). Every
``decision_interval`` steps -- with ``agent.decision_cadence`` EARLY also sooner, when the
policy's ``next_decision_in`` elapses or the last plan reached its (non-target) goal or
found it unreachable -- the local window is re-centred on the agent and the
:class:`LongTermGoalPolicy` picks a goal in it.
The :class:`FMMPlanner` then plans in the one fixed frame of the episode, the global
map: a decision's local goal mask is pasted into global cells at the window origin it
was decided in. Once the tracker accepts the target, the goal becomes the target's cells
and the planner may STOP within the success distance.

Cost per step: the planner needs the global obstacle (and explored) channel as numpy
bools, two thresholded views of the map tensor; the local window and the policy input
are built only at decisions; fast marching runs on windows with field re-use
(:mod:`objnav.planning`).

A decision may also give its goal in global cells (``GoalDecision.global_goal_mask``:
targets beyond the local window) and the obstacles the planner should use
(``GoalDecision.planner_obstacle``), as the oracle does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
import numpy as np
import torch

from objnav.agents.base import Agent, EpisodeInfo, GoalDecision, LongTermGoalPolicy, MapDebugState, PolicyContext
from objnav.agents.config import AgentConfig, DecisionCadence
from objnav.embodiment import Embodiment
from objnav.agents.modular_goals import ApproachGoal, TargetPixels
from objnav.mapping.channels import EXPLORED, OBSTACLE, category_channel
from objnav.mapping.config import MappingConfig
from objnav.mapping.mapper import SemanticMapper
from objnav.mapping.policy_maps import policy_input
from objnav.perception.segmenter import GroundTruthSegmenter, Segmenter
from objnav.planning.config import PlannerConfig
from objnav.planning.planner import FMMPlanner, PlanReason, PlanResult
from objnav.planning.targets import choose_goal, make_tracker
from objnav.types import Action, Observations

# Map channels are 0/1 (categories may hold scores); a cell counts from this value up.
MAP_THRESHOLD = 0.5
# Keeps the planner's agent position strictly inside the map when the agent walks off it.
EDGE_EPS_CELLS = 1e-3
# A bump is remembered as one obstacle cell this far beyond the body's front (cells).
BUMP_AHEAD_CELLS = 0.5
# Steps until a new decision after the long-term goal turned out unreachable.
UNREACHABLE_RETRY_STEPS = 3
TIMING_KEYS = ("perception", "mapping", "policy", "planning")


class ModularAgent(Agent):
    """Segmenter + semantic map + long-term-goal policy + FMM local policy (one episode at a time)."""

    def __init__(
        self,
        policy: LongTermGoalPolicy,
        mapping_cfg: MappingConfig | None = None,
        planner_cfg: PlannerConfig | None = None,
        agent_cfg: AgentConfig | None = None,
        segmenter: Segmenter | None = None,
        body: Embodiment | None = None,
    ) -> None:
        self.cfg = agent_cfg or AgentConfig()
        self.cfg.validate()
        self._early = self.cfg.decision_cadence is DecisionCadence.EARLY
        self.mapping_cfg = mapping_cfg or MappingConfig()
        self.body = body or Embodiment()
        self.policy = policy
        self.name = f"modular-{policy.name}"
        self.needs_privileged = policy.needs_privileged
        self.segmenter = segmenter or GroundTruthSegmenter()
        self.mapper = SemanticMapper(self.mapping_cfg, self.body)
        self.state = self.mapper.new_state(1, torch.device(self.cfg.device))
        self.planner = FMMPlanner(planner_cfg or PlannerConfig(), self.mapping_cfg.cell_m, self.body)
        g = self.mapping_cfg.global_cells
        self.tracker = make_tracker(self.planner.cfg, (g, g), self.mapping_cfg.cell_m,
                                    ground_truth=self.segmenter.ground_truth)
        self._pixels = TargetPixels(self.mapping_cfg)
        pcfg = self.planner.cfg
        self._approach = ApproachGoal(self.body.success_distance_m - pcfg.stop_margin_m - pcfg.goal_reached_m,
                                      self.mapping_cfg.cell_m)
        self.timings = {k: 0.0 for k in TIMING_KEYS}
        # Seconds per stage accumulate in ``timings``; a benchmark on a shared machine may
        # swap in ``time.process_time`` to count CPU time instead of wall time.
        self.clock: Callable[[], float] = time.perf_counter
        self.reset(EpisodeInfo())

    def reset(self, info: EpisodeInfo) -> None:
        self.info = info
        self.state.reset()
        self.planner.reset()
        self.tracker.reset()
        self.policy.reset()
        self.steps = 0
        self.decisions = 0
        self.trajectory: list[tuple[float, float]] = []
        self._decision: GoalDecision | None = None
        self._goal_global = np.zeros((self.mapping_cfg.global_cells,) * 2, dtype=bool)
        self._goal_origin = np.zeros(2, dtype=np.int64)
        self._until_decision = 0
        self._goal_was_away = False
        self._last_action: Action | None = None
        self._last_plan: PlanResult | None = None
        self._stop_goal = False
        self._approach.clear()
        self._blocked = np.zeros((self.mapping_cfg.global_cells,) * 2, dtype=bool)
        self._bumped = False
        self._last_heading = 0.0

    # ------------------------------------------------------------------ the step
    def act(self, obs: Observations) -> Action:
        if self.steps >= self.cfg.max_steps - 1:
            return self._finish(Action.STOP)
        t0 = self.clock()
        masks = torch.as_tensor(self.segmenter.predict(obs))[None]  # (1, C, H, W)
        t1 = self.clock()
        self.mapper.update(self.state, np.asarray(obs.depth, dtype=np.float32)[None], masks,
                           np.asarray(obs.pose, dtype=np.float32)[None], obs.intrinsics, obs.camera,
                           tuple(obs.depth_range))
        target = masks[0, obs.goal].cpu().numpy()
        if self.tracker.wants_seen:  # the evidence tracker takes flat cell indices
            seen = self._pixels.seen_indices(obs, self.planner.cfg.target_miss_range_m)
            self.tracker.update_cells(self._pixels.cell_indices(obs, target), seen, self._agent_rc())
        else:
            self.tracker.update(self._pixels.cells(obs, target))
        t2 = self.clock()
        if self._until_decision <= 0:
            self._decide(obs)
        t3 = self.clock()
        action = self._plan(obs)
        t4 = self.clock()
        for key, dt in zip(TIMING_KEYS, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            self.timings[key] += dt
        return self._finish(action)

    def _finish(self, action: Action) -> Action:
        self.trajectory.append(tuple(float(v) for v in self._agent_rc()))
        self.steps += 1
        self._until_decision -= 1
        self._last_action = action
        return action

    # ------------------------------------------------------------------ decisions
    def _decide(self, obs: Observations) -> None:
        """Re-centre the window, ask the policy, and paste its goal into global cells."""
        state, cfg = self.state, self.mapping_cfg
        state.recenter()
        origin = state.local_origin[0].cpu().numpy()
        local_maps = state.local_maps()[0].cpu().numpy()
        if self._bumped:
            l = cfg.local_cells
            window = self._blocked[origin[0] : origin[0] + l, origin[1] : origin[1] + l]
            local_maps[OBSTACLE] = np.maximum(local_maps[OBSTACLE], window)
        ctx = PolicyContext(
            policy_input=policy_input(state, obs.goal, cfg),
            local_maps=local_maps,
            agent_local_rc=state.agent_local_cells()[0].cpu().numpy(),
            heading=float(obs.pose[2]),
            goal=int(obs.goal),
            step=self.steps,
            local_origin_rc=origin.copy(),
            privileged=self.info.privileged,
        )
        decision = self.policy.decide(ctx)
        l = cfg.local_cells
        if np.shape(decision.goal_mask) != (l, l):
            raise ValueError(f"policy '{self.policy.name}' returned a goal_mask of shape "
                             f"{np.shape(decision.goal_mask)}, the local window is ({l}, {l})")
        glob = decision.global_goal_mask
        if glob is None:
            glob = np.zeros((cfg.global_cells,) * 2, dtype=bool)
            glob[origin[0] : origin[0] + l, origin[1] : origin[1] + l] = decision.goal_mask
        self._goal_global = np.asarray(glob, dtype=bool)
        self._goal_origin = origin
        self._decision = decision
        interval = self.body.decision_interval
        asked = interval if decision.next_decision_in is None or not self._early else int(decision.next_decision_in)
        self._until_decision = max(1, min(interval, asked))
        self.decisions += 1
        self._goal_was_away = False

    # ------------------------------------------------------------------ planning
    def _plan(self, obs: Observations) -> Action:
        decision = self._decision
        assert decision is not None
        maps = self.state.maps[0]
        obstacle = decision.planner_obstacle
        if obstacle is None:
            obstacle = maps[OBSTACLE].cpu().numpy() >= MAP_THRESHOLD
        if self._bumped:
            obstacle = obstacle | self._blocked
        explored = maps[EXPLORED].cpu().numpy() >= MAP_THRESHOLD
        if decision.target_found:
            goal, stop = self._goal_global, True
        else:
            goal, stop = choose_goal(self._goal_global, self.tracker.accepted_mask())
        self._stop_goal = stop
        agent_rc, heading = self._agent_rc(), float(obs.pose[2])
        if stop and self._approach.holds(goal):
            # The target is walled off by what it stands on or beside: walk to the free
            # cells within reach of it instead and STOP on arriving there.
            result = self.planner.plan(obstacle, self._approach.mask, agent_rc, heading, False, explored=explored,
                                       last_action=self._last_action)
            if result.goal_reached:
                result = replace(result, action=Action.STOP, reason=PlanReason.TARGET_REACHED)
        else:
            result = self.planner.plan(obstacle, goal, agent_rc, heading, stop, explored=explored,
                                       last_action=self._last_action)
            if stop and not result.reachable:
                # One plan() per step (a second would see a blocked move): approach from the next.
                self._approach.build(goal, obstacle)
        if result.collision and self.cfg.remember_bumps:
            self._remember_bump(agent_rc)
        self._last_plan = result
        self._last_heading = heading
        action = result.action
        at_target = stop and result.reason == PlanReason.TARGET_REACHED
        if action == Action.STOP and not at_target and self.cfg.stop_only_at_target:
            action = Action.TURN_LEFT  # nothing reachable is left: look round (and, EARLY, decide again soon)
            self._sooner(UNREACHABLE_RETRY_STEPS)
        # A goal the agent stood at from the moment it was chosen (a policy insisting on
        # where the agent is) waits for the regular interval: no decision every step.
        was_away = self._goal_was_away
        self._goal_was_away |= not result.goal_reached
        if not stop and result.goal_reached and was_away:
            self._sooner(0)  # reached: a new long-term goal next step
        elif not stop and not result.reachable:
            # Unreachable: the planner's own fallbacks (frontier) move the agent meanwhile;
            # a new goal soon, not every step (a decision costs a dozen milliseconds).
            self._sooner(UNREACHABLE_RETRY_STEPS)
        return action

    def _sooner(self, steps: int) -> None:
        """The next decision within ``steps`` steps (cadence EARLY only; FIXED keeps its interval)."""
        if self._early:
            self._until_decision = min(self._until_decision, steps)

    def _remember_bump(self, agent_rc: np.ndarray) -> None:
        """Keep a blocked move's evidence as an obstacle for the rest of the episode.

        The planner's own collision map is cleared by its "clear_collisions" fallback
        whenever that reopens the way -- the very way the last move found blocked -- so an
        obstacle the camera cannot see (below its view, a thin leg) was bumped into every
        step until the episode ended. One cell just beyond the body's front, in the move's
        direction, becomes an obstacle the planner dilates like any other (a whole
        collision rectangle, dilated, boxed agents in: 84% vs 92% success of the frontier
        agent on 25 val episodes).
        """
        ahead = (self.body.agent_radius_m / self.mapping_cfg.cell_m) + BUMP_AHEAD_CELLS
        r = int(math.floor(agent_rc[0] + ahead * math.sin(self._last_heading)))
        c = int(math.floor(agent_rc[1] + ahead * math.cos(self._last_heading)))
        g = self.mapping_cfg.global_cells
        if 0 <= r < g and 0 <= c < g:
            self._blocked[r, c] = True
            self._bumped = True

    def _agent_rc(self) -> np.ndarray:
        """Continuous (row, col) of the agent in the global map, clamped inside it."""
        rc = self.state.agent_cells_float()[0].cpu().numpy().astype(np.float64)
        return np.clip(rc, 0.0, self.mapping_cfg.global_cells - EDGE_EPS_CELLS)

    # ------------------------------------------------------------------ pictures
    def debug_state(self) -> MapDebugState:
        """Copies of what a video frame shows: maps, trajectory, goals, the plan and why."""
        state = self.state
        plan = self._last_plan
        decision = self._decision
        return MapDebugState(
            step=self.steps,
            decisions=self.decisions,
            global_maps=state.maps[0].cpu().numpy().copy(),
            visited=state.visited[0].cpu().numpy().copy(),
            local_maps=state.local_maps()[0].cpu().numpy(),
            local_origin=state.local_origin[0].cpu().numpy().copy(),
            agent_rc=self._agent_rc(),
            heading=float(state.pose[0, 2]),
            trajectory=np.asarray(self.trajectory, dtype=np.float64).reshape(-1, 2),
            long_term_goal=self._goal_global.copy(),
            long_term_goal_local=None if decision is None else np.asarray(decision.goal_mask).copy(),
            goal_origin=self._goal_origin.copy(),
            target_cells=self.tracker.accepted_mask().copy(),
            target_found=bool(self._stop_goal),
            short_term_goal=None if plan is None else plan.short_term_goal_rc,
            reason=None if plan is None else plan.reason,
            attempts=() if plan is None else plan.attempts,
            collision_map=None if self.planner.collisions is None else self.planner.collisions.mask.copy(),
            bumped_cells=self._blocked.copy(),
            timings=dict(self.timings),
        )

    def target_channel(self) -> np.ndarray:
        """(G, G) the accumulated map channel of the current goal category (for pictures)."""
        return self.state.maps[0, category_channel(self.info.goal, self.mapping_cfg)].cpu().numpy()
