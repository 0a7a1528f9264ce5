"""objnav.stored: the one checker of stored fields shows a wrong value short and cheaply."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from objnav.errors import UserError
from objnav.stored import SHOWN_CHARS, FieldCheck, shown


@pytest.mark.parametrize("value, text", [
    (3, "3"), (None, "None"), (True, "True"), ([0.1], "[0.1]"),
    ({"mean": 0.5, "ci95": [0.1]}, "{'mean': 0.5, 'ci95': [0.1]}"),  # small: shown whole
    (torch.zeros(2, 3), "a tensor of shape (2, 3)"), (np.zeros(4), "a tensor of shape (4,)"),
    ({"weight": torch.zeros(1000, 1000)}, "a dict"),  # a tensor inside: its text is never made
    (list(range(20)), "a list"), ({"k": "v" * 80}, "a dict"),  # too many items / too long
])
def test_a_wrong_value_is_shown_short(value, text: str) -> None:
    assert shown(value) == text


def test_long_text_is_cut() -> None:
    text = shown("x" * 500)
    assert text.endswith("...") and len(text) == SHOWN_CHARS + 3


class _Error(UserError):
    pass


def test_a_field_check_names_the_file_and_the_full_path() -> None:
    check = FieldCheck("f.json", _Error).at("per_house").at('["val/h.glb"]')
    with pytest.raises(_Error) as err:
        check.number({"spl": "0.3"}, "spl")
    assert str(err.value) == "f.json: field 'per_house[\"val/h.glb\"].spl' must be a number, got '0.3'"
    assert (err.value.file, err.value.field) == ("f.json", 'per_house["val/h.glb"].spl')
    assert str(check.lacking("dts")) == "f.json: field 'per_house[\"val/h.glb\"].dts' missing"
