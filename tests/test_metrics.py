"""Metrics of hand-built trajectories, numbers computed by hand (SPEC section 1)."""

import math

import numpy as np
import pytest

from objnav.task.metrics import (
    EpisodeMetrics,
    aggregate,
    dts,
    is_success,
    soft_spl,
    spl,
    summarize,
)
from objnav.types import Action

F, L, R, S = Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT, Action.STOP


def run(start: float, steps: list[tuple[int, float, bool, float]], protocol: str = "end") -> EpisodeMetrics:
    m = EpisodeMetrics(start_distance_m=start, protocol=protocol)
    for action, moved, collided, dist in steps:
        m.step(action, moved, collided, dist)
    if not m.done:
        m.end()
    return m


def test_straight_corridor_is_perfect() -> None:
    # 4 m corridor to the region: 16 forward steps of 0.25 m, then STOP inside.
    steps = [(F, 0.25, False, 4.0 - 0.25 * (i + 1)) for i in range(16)] + [(S, 0.0, False, 0.0)]
    m = run(4.0, steps)
    assert m.success and m.spl == pytest.approx(1.0) and m.softspl == pytest.approx(1.0)
    assert m.dts == 0.0 and m.path_length_m == pytest.approx(4.0) and m.steps == 17


def test_detour_spl_is_shortest_over_travelled() -> None:
    # l = 3 m but the agent walks 5 m (20 moves) with two turns, one blocked move.
    steps = [(F, 0.25, False, 2.0)] * 10 + [(L, 0.0, False, 2.0), (F, 0.0, True, 2.0)]
    steps += [(F, 0.25, False, 1.0)] * 10 + [(R, 0.0, False, 0.0), (S, 0.0, False, 0.0)]
    m = run(3.0, steps)
    assert m.success and m.collisions == 1
    assert m.path_length_m == pytest.approx(5.0)
    assert m.spl == pytest.approx(3.0 / 5.0)
    assert m.softspl == pytest.approx(3.0 / 5.0)


def test_failed_episode_scores_zero_spl_and_partial_softspl() -> None:
    # Start 6 m away, walk 2.5 m, end 4 m from the region at the step limit.
    m = run(6.0, [(F, 0.25, False, 6.0 - 0.2 * (i + 1)) for i in range(10)])
    assert not m.success and m.spl == 0.0
    assert m.dts == pytest.approx(4.0)
    # SoftSPL = (1 - 4/6) * 6 / max(2.5, 6) = 1/3.
    assert m.softspl == pytest.approx(1.0 / 3.0)


def test_softspl_multiplies_progress_by_efficiency_when_both_are_below_one() -> None:
    """Both factors < 1: a min(progress, efficiency) or progress-only SoftSPL would score 0.5."""
    # Start 4 m away, walk 6 m (24 moves of 0.25 m), end 2 m from the region at the step limit.
    m = run(4.0, [(F, 0.25, False, 4.0 - (i + 1) / 12.0) for i in range(24)])
    assert m.path_length_m == pytest.approx(6.0) and m.distance_to_goal_m == pytest.approx(2.0)
    assert not m.success and m.spl == 0.0  # failed: S = 0
    assert m.dts == pytest.approx(2.0)  # 2 m from the region
    assert m.softspl == pytest.approx(1.0 / 3.0)  # (1 - 2/4) * 4 / max(6, 4) = 1/2 * 2/3 = 1/3
    assert soft_spl(2.0, 4.0, 6.0) == pytest.approx(1.0 / 3.0)  # the same by the pure function


def test_stop_outside_fails_under_both_protocols() -> None:
    for protocol in ("end", "stop"):
        m = run(2.0, [(F, 0.25, False, 1.75), (S, 0.0, False, 1.75)], protocol)
        assert not m.success and m.spl == 0.0 and m.dts == pytest.approx(1.75)


def test_inside_without_stop_depends_on_protocol() -> None:
    steps = [(F, 0.25, False, 1.75 - 0.25 * (i + 1)) for i in range(7)]  # ends at 0 m
    end = run(1.75, steps, "end")
    stop = run(1.75, steps, "stop")
    assert end.success and end.spl == pytest.approx(1.0)
    assert not stop.success and stop.spl == 0.0
    # SoftSPL does not need STOP: the agent made all the progress.
    assert stop.softspl == pytest.approx(1.0)
    with_stop = run(1.75, steps + [(S, 0.0, False, 0.0)], "stop")
    assert with_stop.success and with_stop.spl == pytest.approx(1.0)


def test_spl_uses_shortest_when_travelled_is_shorter() -> None:
    # Discretisation can make p < l; max(p, l) caps SPL at 1.
    assert spl(True, 2.0, 1.9) == 1.0
    assert spl(False, 2.0, 2.0) == 0.0
    assert spl(True, 0.0, 0.0) == 1.0


def test_pure_functions_and_errors() -> None:
    assert is_success(0.0, False, "end") and not is_success(0.0, False, "stop")
    assert not is_success(0.01, True, "stop")
    assert soft_spl(10.0, 5.0, 5.0) == 0.0  # moved away: clipped at 0
    assert dts(0.0) == 0.0
    with pytest.raises(ValueError, match="protocol"):
        is_success(0.0, True, "maybe")
    with pytest.raises(ValueError, match="start distance"):
        EpisodeMetrics(start_distance_m=math.inf)
    m = run(1.0, [(S, 0.0, False, 0.0)])
    with pytest.raises(RuntimeError):
        m.step(F, 0.25, False, 0.0)


def test_summary_normal_ci_by_hand() -> None:
    # values 0, 1, 1, 0: mean 0.5, s = sqrt(1/3), half width 1.96 s / 2.
    s = summarize([0.0, 1.0, 1.0, 0.0], method="normal")
    half = 1.959963984540054 * math.sqrt(1.0 / 3.0) / 2.0
    assert s.mean == 0.5 and s.n == 4
    assert (s.ci_low, s.ci_high) == pytest.approx((0.5 - half, 0.5 + half))
    assert math.isnan(summarize([1.0]).ci_low)


def test_default_interval_stays_in_the_possible_range() -> None:
    # 4 successes of 5: the normal interval pokes above 1, the bootstrap one cannot.
    values = [1.0, 1.0, 1.0, 1.0, 0.0]
    assert summarize(values, method="normal").ci_high > 1.0
    s = summarize(values)
    assert 0.0 <= s.ci_low <= s.mean <= s.ci_high <= 1.0
    assert summarize([2.0, 2.0, 2.0]).ci_low == 2.0  # no spread, no interval width


def test_bootstrap_interval_of_four_successes_in_five_by_hand() -> None:
    """Pins the percentile bootstrap's bounds: a clipped normal interval would give 0.408 below."""
    s = summarize([1.0, 1.0, 1.0, 1.0, 0.0])
    # Resampled mean k/5, k ~ Bin(5, 0.8): P(k <= 1) = 0.0067 < 0.025 < P(k <= 2) = 0.058, so the 2.5% point is 2/5.
    assert s.ci_low == pytest.approx(0.4, abs=1e-12)
    # P(k <= 4) = 1 - 0.8^5 = 0.672 < 0.975, so the 97.5% point is k = 5: 1.0.
    assert s.ci_high == pytest.approx(1.0, abs=1e-12)
    assert s.mean == pytest.approx(0.8) and s.n == 5
    # Normal: 0.8 - 1.96 sqrt(0.2 / 5) = 0.408 (s = sqrt(0.2)); the bootstrap does not give that.
    assert summarize([1.0, 1.0, 1.0, 1.0, 0.0], method="normal").ci_low == pytest.approx(
        0.8 - 1.959963984540054 * math.sqrt(0.2 / 5.0))


def test_bootstrap_ci_brackets_mean_and_is_deterministic() -> None:
    values = [0.0] * 30 + [1.0] * 70
    a = summarize(values, method="bootstrap")
    b = summarize(values, method="bootstrap")
    assert a == b and a.ci_low < 0.7 < a.ci_high
    # Close to the normal interval for a sample this size.
    assert a.half_width == pytest.approx(summarize(values, method="normal").half_width, rel=0.15)


def test_aggregate_over_episode_dicts() -> None:
    good = run(1.0, [(F, 0.25, False, 0.0), (S, 0.0, False, 0.0)]).as_dict()
    bad = run(1.0, [(S, 0.0, False, 1.0)]).as_dict()
    out = aggregate([good, bad, good, bad])
    assert out["success"].mean == 0.5
    assert out["dts"].mean == pytest.approx(0.5)
    assert out["spl"].mean == pytest.approx(0.5)  # l = 1 > p = 0.25 -> SPL 1 for the good ones
    with pytest.raises(KeyError, match="nope"):
        aggregate([good], keys=("nope",))


def test_outcome_split_and_view_rule() -> None:
    from objnav.task.metrics import NEAR_TARGET_DTS_M, SEEN_MIN_PIXELS, SEEN_RANGE_M, Outcome, episode_outcome, target_in_view

    assert episode_outcome(True, True, 0.0, True) is Outcome.SUCCESS
    assert episode_outcome(False, True, NEAR_TARGET_DTS_M + 0.01, True) is Outcome.FALSE_POSITIVE_STOP
    assert episode_outcome(False, True, NEAR_TARGET_DTS_M, False) is Outcome.SEEN_NOT_REACHED
    assert episode_outcome(False, False, 5.0, True) is Outcome.SEEN_NOT_REACHED
    assert episode_outcome(False, False, 5.0, False) is Outcome.TIMEOUT_EXPLORING
    # At the step limit a STOP (the modular agents' on their last step) is the limit's, not a choice.
    assert episode_outcome(False, True, 5.0, False, used_every_step=True) is Outcome.TIMEOUT_EXPLORING
    assert episode_outcome(False, True, 5.0, True, used_every_step=True) is Outcome.SEEN_NOT_REACHED
    assert episode_outcome(True, True, 0.0, True, used_every_step=True) is Outcome.SUCCESS
    sem = np.zeros((10, 10), dtype=np.uint8)
    depth = np.full((10, 10), SEEN_RANGE_M, dtype=np.float32)
    sem.flat[:SEEN_MIN_PIXELS] = 3
    assert target_in_view(sem, depth, 3) and not target_in_view(sem, depth, 2)
    depth.flat[0] = SEEN_RANGE_M + 0.01  # one pixel too far: one short of the count
    assert not target_in_view(sem, depth, 3)
