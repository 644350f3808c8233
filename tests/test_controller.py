"""Eq. 9 on hand-made grids whose minima are known in advance."""

from __future__ import annotations

import numpy as np
import pytest

from terrainctl.core.supervisor import normalise, speed_table
from terrainctl.errors import ConfigError


def test_normalise_is_min_max() -> None:
    np.testing.assert_allclose(normalise(np.array([1.0, 2.0, 3.0])), [0.0, 0.5, 1.0])
    np.testing.assert_allclose(normalise(np.array([2.0, 2.0])), [0.0, 0.0])


def test_eq9_minima_on_a_hand_made_grid() -> None:
    # std(a_z) over lift 0.8: sand flat (bumpiness does not grow with speed), rocks steep.
    # all six values: 1, 1, 1, 1, 2, 5 → normalised (x - 1) / 4: 0, 0, 0, 0, .25, 1
    terrains = ["sand", "sand", "sand", "rocks", "rocks", "rocks"]
    v_down = np.array([0.6, 0.7, 0.8, 0.6, 0.7, 0.8])
    std_z = np.array([1.0, 1.0, 1.0, 1.0, 2.0, 5.0])
    table = speed_table(terrains, v_down, std_z, lift=0.8)
    # sand:  (1 - .6 + 0)/2 = .2,  (1 - .7 + 0)/2 = .15,  (1 - .8 + 0)/2 = .1  → 0.8
    # rocks: (1 - .6 + 0)/2 = .2,  (1 - .7 + .25)/2 = .275, (1 - .8 + 1)/2 = .6 → 0.6
    assert table.terrains == ["rocks", "sand"]
    assert table.speeds == [0.6, 0.7, 0.8]
    np.testing.assert_allclose(table.performance, [[0.2, 0.275, 0.6], [0.2, 0.15, 0.1]])
    assert table.optimum() == {"rocks": 0.6, "sand": 0.8}


def test_ties_go_to_the_faster_speed() -> None:
    # std(a_z) 0, .2, 1, 1 → normalised (min 0, max 1) the same;
    # grass: (1 - .5 + 0)/2 = .25 and (1 - .7 + .2)/2 = .25 — a tie, so the faster 0.7
    terrains = ["grass", "grass", "other", "other"]
    v_down = np.array([0.5, 0.7, 0.5, 0.7])
    std_z = np.array([0.0, 0.2, 1.0, 1.0])
    table = speed_table(terrains, v_down, std_z, lift=0.5)
    np.testing.assert_allclose(table.performance[0], [0.25, 0.25])
    assert table.optimum()["grass"] == 0.7


@pytest.mark.parametrize(
    ("terrains", "v_down", "std_z", "message"),
    [
        (["a", "a", "b"], [0.6, 0.7, 0.6], [1.0, 2.0, 3.0], "no trial of 'b' at v_down 0.7"),
        (["a", "b"], [0.6, 0.6], [1.0, 2.0], "only one v_down"),
        (["a", "a"], [0.6, 0.7], [1.0, np.nan], "NaN"),
    ],
)
def test_bad_grids_are_clear_errors(
    terrains: list[str], v_down: list[float], std_z: list[float], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        speed_table(terrains, np.array(v_down), np.array(std_z), lift=0.8)
