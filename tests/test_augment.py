"""Augmentations keep the map's content: checked against numpy slicing and geometry."""

import math

import numpy as np
import pytest
import torch

from objnav.agents.augment import (
    NoAugmentation,
    RandomFlip,
    RandomGrayscale,
    RandomRotate,
    RandomShift,
    centre_crop,
    make_augmentation,
)
from objnav.agents.drq_config import AugmentationKind, DrqConfig

SIZE, CROP, PAD = 40, 34, 4


def _maps(batch: int = 6, channels: int = 3, size: int = SIZE, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return (torch.rand((batch, channels, size, size), generator=g) > 0.6).float()


def test_shift_is_the_drawn_translation_of_the_edge_padded_map() -> None:
    x = _maps()
    shift = RandomShift(PAD, CROP)
    params = shift.sample(x.shape[0], SIZE, torch.Generator().manual_seed(1))
    assert params.shape == (6, 2) and params.min() >= 0 and params.max() <= SIZE + 2 * PAD - CROP
    out = shift.apply(x, params).numpy()
    padded = np.pad(x.numpy(), ((0, 0), (0, 0), (PAD, PAD), (PAD, PAD)), mode="edge")
    for b, (r, c) in enumerate(params.tolist()):
        np.testing.assert_array_equal(out[b], padded[b, :, r : r + CROP, c : c + CROP])


def test_shift_draws_are_per_sample_and_cover_the_whole_range() -> None:
    shift = RandomShift(PAD, 208)
    params = shift.sample(4000, 240, torch.Generator().manual_seed(2))
    assert params.min() == 0 and params.max() == 240 + 2 * PAD - 208  # the paper: 240 -> 208
    assert len({tuple(p) for p in params.tolist()}) > 500  # samples draw independently


def test_centre_crop_is_the_mean_shift_and_plain_slicing() -> None:
    x = _maps()
    lo = (SIZE - CROP) // 2
    np.testing.assert_array_equal(centre_crop(x, CROP).numpy(), x.numpy()[..., lo : lo + CROP, lo : lo + CROP])
    centre = torch.full((x.shape[0], 2), (SIZE + 2 * PAD - CROP) // 2)
    torch.testing.assert_close(RandomShift(PAD, CROP).apply(x, centre), centre_crop(x, CROP))
    with pytest.raises(ValueError, match="centre-crop"):
        centre_crop(x, CROP + 1)


def test_flip_rate_is_p_per_axis_and_flips_exactly() -> None:
    flip = RandomFlip(0.1, CROP)
    params = flip.sample(20000, SIZE, torch.Generator().manual_seed(3))
    rates = params.float().mean(0)
    assert torch.all((rates - 0.1).abs() < 0.01), rates  # 3 sigma is 0.0064
    x = _maps(batch=4)
    chosen = torch.tensor([[False, False], [True, False], [False, True], [True, True]])
    out = flip.apply(x, chosen).numpy()
    c = centre_crop(x, CROP).numpy()
    np.testing.assert_array_equal(out[0], c[0])
    np.testing.assert_array_equal(out[1], c[1][:, :, ::-1])
    np.testing.assert_array_equal(out[2], c[2][:, ::-1, :])
    np.testing.assert_array_equal(out[3], c[3][:, ::-1, ::-1])


def test_grayscale_replaces_channels_by_their_mean_for_chosen_samples() -> None:
    x = torch.rand(3, 4, SIZE, SIZE)
    out = RandomGrayscale(0.5, CROP).apply(x, torch.tensor([True, False, True]))
    c = centre_crop(x, CROP)
    torch.testing.assert_close(out[1], c[1])
    for b in (0, 2):
        for ch in range(4):
            torch.testing.assert_close(out[b, ch], c[b].mean(0))
    rate = RandomGrayscale(0.1, CROP).sample(20000, SIZE, torch.Generator().manual_seed(4)).float().mean()
    assert abs(rate.item() - 0.1) < 0.01


def _line_angle_deg(img: np.ndarray) -> float:
    """Angle (CCW on screen, rows down) of the line through the lit cells, by least squares."""
    rows, cols = np.nonzero(img > 0.5)
    x, y = cols - cols.mean(), -(rows - rows.mean())  # y up
    return math.degrees(math.atan2(2 * (x * y).sum(), ((x * x) - (y * y)).sum()) / 2)


def test_rotate_turns_a_line_by_the_drawn_angle_with_nearest_sampling() -> None:
    size, crop = 101, 81  # odd: the centre row is a cell row
    x = torch.zeros(3, 1, size, size)
    x[:, 0, size // 2, 10:-10] = 1.0  # a horizontal line through the centre
    angles = torch.tensor([math.radians(4.0), math.radians(-2.5), 0.0])
    out = RandomRotate(5.0, crop).apply(x, angles)
    assert set(out.unique().tolist()) <= {0.0, 1.0}  # nearest: binary stays binary
    for b, expected in enumerate([4.0, -2.5, 0.0]):
        assert abs(_line_angle_deg(out[b, 0].numpy()) - expected) < 0.3
    torch.testing.assert_close(out[2], centre_crop(x, crop)[2])  # zero angle is the centre crop


def test_rotate_draws_stay_within_the_range() -> None:
    deg = torch.rad2deg(RandomRotate(5.0, CROP).sample(5000, SIZE, torch.Generator().manual_seed(5)))
    assert deg.min() >= -5.0 and deg.max() <= 5.0 and deg.min() < -4.9 and deg.max() > 4.9


def test_registry_gives_every_augmentation_at_the_crop_size() -> None:
    cfg = DrqConfig(input_size=SIZE, crop_size=CROP)
    x = _maps()
    for name in AugmentationKind:
        out = make_augmentation(name, cfg)(x, torch.Generator().manual_seed(0))
        assert out.shape == (6, 3, CROP, CROP), name
    torch.testing.assert_close(NoAugmentation(CROP)(x), centre_crop(x, CROP))
    with pytest.raises(ValueError, match="unknown augmentation 'blur'"):
        make_augmentation("blur", cfg)


def test_same_generator_seed_gives_same_views() -> None:
    x = _maps()
    shift = RandomShift(PAD, CROP)
    aug = make_augmentation("shift", DrqConfig(input_size=SIZE, crop_size=CROP, shift_pad=PAD))
    a = aug(x, torch.Generator().manual_seed(7))
    b = aug(x, torch.Generator().manual_seed(7))
    torch.testing.assert_close(a, b)
    # Each view is the translation its seed draws (the same draws as RandomShift's own), and
    # another seed draws other translations: an augmentation that did nothing would fail both.
    drawn = shift.sample(x.shape[0], SIZE, torch.Generator().manual_seed(7))
    torch.testing.assert_close(a, shift.apply(x, drawn))
    other = shift.sample(x.shape[0], SIZE, torch.Generator().manual_seed(8))
    assert not torch.equal(drawn, other)
    assert not torch.equal(a, aug(x, torch.Generator().manual_seed(8)))
    assert not torch.equal(a, centre_crop(x, CROP)) and (drawn != PAD).any()
