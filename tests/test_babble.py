"""The babbling schedule: the 9 degree grid, every point once, small and large moves mixed."""

import numpy as np
import pytest

from ffksm_lite.collection.babble import BabbleSchedule, grid_values_deg

LIMITS = np.array([[-90.0, 90.0]] * 4)


def test_the_paper_grid_has_21_values_per_joint():
    vals = grid_values_deg(LIMITS, 9.0)
    assert [len(v) for v in vals] == [21] * 4
    assert vals[0][0] == -90 and vals[0][-1] == 90
    assert len(BabbleSchedule(LIMITS, 9.0)) == 21**4


def test_every_grid_point_is_visited_exactly_once():
    s = BabbleSchedule(LIMITS, 45.0, seed=1, block_size=100)  # 5^4 = 625 points
    cmds = np.array([s.command(k) for k in range(len(s))])
    assert len({tuple(c) for c in cmds}) == 625
    with pytest.raises(IndexError):
        s.command(625)


def test_the_schedule_is_a_pure_function_of_seed_and_index():
    a, b = BabbleSchedule(LIMITS, 9.0, seed=5), BabbleSchedule(LIMITS, 9.0, seed=5)
    ks = [0, 99, 100, 123456, 7]
    np.testing.assert_array_equal([a.command(k) for k in ks], [b.command(k) for k in ks])
    assert not np.array_equal(BabbleSchedule(LIMITS, 9.0, seed=6).command(0), a.command(0))


def test_consecutive_commands_mix_small_and_large_moves():
    s = BabbleSchedule(LIMITS, 9.0, seed=0)
    cmds = np.array([s.command(k) for k in range(2000)])
    moves = np.abs(np.diff(cmds, axis=0)).max(axis=1)
    assert (moves <= 45).mean() > 0.1 and (moves >= 90).mean() > 0.1  # measured: 16% and 54%
    # a short prefix already covers the action space: each joint takes all of its grid values
    for j in range(4):
        assert len(np.unique(cmds[:300, j])) == 21
        assert abs(cmds[:300, j].mean()) < 15
