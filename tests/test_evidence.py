"""Goal denoising for a learned segmenter: log-odds evidence over frames and viewpoints."""

from __future__ import annotations

import numpy as np
import pytest

from objnav.planning.config import PlannerConfig
from objnav.planning.evidence import EvidenceTracker
from objnav.planning.targets import TargetTracker, make_tracker

SHAPE = (40, 40)


def _blob(r: int, c: int, size: int = 3) -> np.ndarray:
    m = np.zeros(SHAPE, bool)
    m[r:r + size, c:c + size] = True
    return m


def _tracker(**kw) -> EvidenceTracker:
    settings = dict(hit_log_odds=1.0, miss_log_odds=0.5, clamp=6.0, accept_log_odds=2.5, min_viewpoints=2,
                    viewpoint_spacing_cells=10.0)
    settings.update(kw)
    return EvidenceTracker(SHAPE, **settings)


def test_single_frame_false_blob_is_rejected_and_fades() -> None:
    t = _tracker()
    blob = _blob(5, 5)
    view = _blob(0, 0, 15)  # the area in view, blob included
    assert not t.update(blob, view, np.array([20.0, 20.0])).any()
    for step in range(6):  # later frames see the place without detecting anything
        assert not t.update(np.zeros(SHAPE, bool), view, np.array([20.0, 20.0 + 11 * (step + 1) % 30])).any()
    assert t.log_odds[blob].max() < 0 and not t.found


def test_blob_seen_from_one_spot_only_is_not_accepted() -> None:
    t = _tracker()
    blob = _blob(5, 5)
    for _ in range(6):  # turning on the spot: many frames, one viewpoint
        t.update(blob, blob, np.array([20.0, 20.0]))
    assert t.log_odds[blob].max() == pytest.approx(6.0) and t.views[blob].max() == 1 and not t.found


def test_consistent_target_from_two_viewpoints_is_accepted_then_withdrawn_without_support() -> None:
    t = _tracker()
    chair = _blob(10, 10, 4)
    positions = [np.array([30.0, 30.0]), np.array([30.0, 30.0]), np.array([18.0, 30.0])]
    results = [t.update(chair, chair, p).any() for p in positions]
    # log-odds 1, 2 (one viewpoint), 3 from a second viewpoint 12 cells away: accepted then.
    assert results == [False, False, True]
    assert np.array_equal(t.accepted_mask(), chair) and t.found
    for k in range(3):  # close views that do not confirm it: 3 -> 1.5 (withdrawn)
        t.update(np.zeros(SHAPE, bool), chair, np.array([5.0 + 11 * k, 5.0]))
    assert not t.found
    t.reset()
    assert not t.found and t.log_odds.sum() == 0 and t.views.sum() == 0


def test_clusters_are_judged_apart_and_best_keeps_one() -> None:
    a, b = _blob(2, 2), _blob(30, 30)
    for cluster, expected in (("all", a | b), ("best", a)):
        t = _tracker(cluster=cluster, min_viewpoints=1, accept_log_odds=2.0)
        for _ in range(3):
            t.update(a, None, None)
        for _ in range(2):
            t.update(b, None, None)
        assert np.array_equal(t.accepted_mask(), expected), cluster
    small = _tracker(min_viewpoints=1, accept_log_odds=1.0, min_cells=10)
    assert not small.update(_blob(0, 0), None, None).any()  # 9 cells < 10


def test_make_tracker_keeps_the_ground_truth_rule() -> None:
    cfg = PlannerConfig()
    assert isinstance(make_tracker(cfg, SHAPE, 0.05, ground_truth=True), TargetTracker)
    learned = make_tracker(cfg, SHAPE, 0.05, ground_truth=False)
    assert isinstance(learned, EvidenceTracker) and learned.spacing == pytest.approx(10.0)
    forced = PlannerConfig(target_evidence="count")
    assert isinstance(make_tracker(forced, SHAPE, 0.05, ground_truth=False), TargetTracker)
    with pytest.raises(ValueError, match="vote"):
        PlannerConfig(target_evidence="vote")


def _reference_frames(t: EvidenceTracker, frames) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The log-odds rule written plainly on whole masks: (log-odds, views, accepted) per frame."""
    from scipy import ndimage

    log_odds = np.zeros(SHAPE, np.float32)
    views = np.zeros(SHAPE, np.int32)
    last_view = np.full(SHAPE, -1)
    view_id, anchor, accepted, out = -1, None, np.zeros(SHAPE, bool), []
    for det, seen, pos in frames:
        if anchor is None or np.hypot(*(pos - anchor)) >= t.spacing:
            anchor, view_id = pos, view_id + 1
        changed = bool(det.any())
        log_odds[det] = np.minimum(log_odds[det] + t.hit, t.clamp)
        fresh = det & (last_view != view_id)
        views[fresh] += 1
        last_view[fresh] = view_id
        missed = seen & ~det & (log_odds > -t.clamp)
        changed |= bool((log_odds[missed] > 0).any())
        log_odds[missed] = np.maximum(log_odds[missed] - t.miss, -t.clamp)
        if changed:
            labels, n = ndimage.label(log_odds > 0, structure=np.ones((3, 3), bool))
            accepted = np.zeros(SHAPE, bool)
            for k in range(1, n + 1):
                cluster = labels == k
                if (log_odds[cluster].max() >= t.accept and views[cluster].max() >= t.min_viewpoints
                        and cluster.sum() >= t.min_cells):
                    accepted |= cluster
        out.append((log_odds.copy(), views.copy(), accepted.copy()))
    return out


def test_flat_cell_updates_follow_the_mask_rule_frame_by_frame() -> None:
    rng = np.random.default_rng(7)
    frames = []
    for step in range(40):
        det = np.zeros(SHAPE, bool)
        for _ in range(rng.integers(0, 3)):  # a true object at (20, 20) and stray blobs
            r, c = (20, 20) if rng.random() < 0.6 else rng.integers(0, 36, 2)
            det[r:r + rng.integers(1, 5), c:c + rng.integers(1, 5)] = True
        seen = np.zeros(SHAPE, bool)
        r, c = rng.integers(0, 25, 2)
        seen[r:r + 15, c:c + 15] = True
        frames.append((det, seen | det, np.array([float(step % 7) * 4.0, 5.0])))
    t = _tracker(min_cells=2)
    reference = _reference_frames(t, frames)
    accepted_any = False
    for (det, seen, pos), (log_odds, views, accepted) in zip(frames, reference):
        seen_flat = np.flatnonzero(seen)
        seen_flat = np.concatenate([seen_flat, seen_flat[::3]])  # repeated cells, as pixels give
        got = t.update_cells(np.flatnonzero(det)[::-1], rng.permutation(seen_flat), pos)
        assert np.array_equal(t.log_odds, log_odds) and np.array_equal(t.views, views)
        assert np.array_equal(got, accepted)
        accepted_any |= bool(accepted.any())
    assert accepted_any  # the sequence does reach acceptance
    with pytest.raises(ValueError, match="cell indices"):
        t.update_cells(np.array([SHAPE[0] * SHAPE[1]]))
