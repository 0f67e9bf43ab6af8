import numpy as np
import pytest

from pave_core.targets import (
    action_chunk,
    horizon_label,
    horizon_target_index,
    local_target_index,
    paired_target_table,
    segment_runs,
    valid_chunk_mask,
)


def test_local_target_index_clips_at_episode_end():
    # T = 7, delta = 3: min(0+3, 7) = 3, min(4+3, 7) = 7, min(6+3, 7) = 7
    assert local_target_index(np.array([0, 4, 6]), 7, 3).tolist() == [3, 7, 7]


@pytest.mark.parametrize(
    "t, T, rho, expected",
    [
        (0, 10, 0.25, 3),  # 0 + 0.25*10 = 2.5 -> 3 (banker's rounding would give 2)
        (4, 10, 0.25, 6),  # 4 + 0.25*6 = 5.5 -> 6 (banker's would also give 6)
        (1, 10, 0.5, 6),  # 1 + 0.5*9 = 5.5 -> 6
        (0, 2, 0.75, 2),  # 0 + 0.75*2 = 1.5 -> 2
        (0, 45, 0.7, 32),  # 0.7*45 = 31.5 exactly; floats say 31.499999999999996 -> 31
        (2, 7, 0.75, 6),  # 2 + 0.75*5 = 5.75 -> 6
        (3, 7, 0.25, 4),  # 3 + 0.25*4 = 4.0 -> 4
        (7, 7, 1.0, 7),  # nothing left: the anchor itself
    ],
)
def test_horizon_target_index_rounds_half_up_exactly(t, T, rho, expected):
    assert int(horizon_target_index(t, T, rho)) == expected


def test_horizon_target_index_is_vectorised_and_clipped():
    # T = 7, rho = 0.5: 0+3.5 -> 4, 5+1 = 6, 6+0.5 -> 7; rho = 1.2 would reach past T -> clipped to 7
    assert horizon_target_index(np.array([0, 5, 6]), 7, 0.5).tolist() == [4, 6, 7]
    assert horizon_target_index(np.array([0, 3]), 7, 1.2).tolist() == [7, 7]


def test_horizon_labels():
    assert [horizon_label(r) for r in (0.25, 0.5, 0.75, 1.0)] == ["0.25", "0.5", "0.75", "1.0"]


def test_segment_runs_treat_a_recurring_id_as_a_new_segment():
    assert segment_runs(np.array([4, 4, 9, 4])).tolist() == [0, 0, 1, 2]


def test_paired_target_table_on_eight_steps_with_break_at_five():
    # L = 8, T = 7, segments {0..4} and {5..7}, delta = 3.
    table = paired_target_table(np.array([0, 0, 0, 0, 0, 1, 1, 1]), delta=3)
    # Per anchor: local min(t+3, 7), then round-half-up of t + rho*(7-t) for rho = .25 .5 .75 1:
    expected_targets = [
        [3, 2, 4, 5, 7],  # t=0: 1.75->2, 3.5->4, 5.25->5
        [4, 3, 4, 6, 7],  # t=1: 2.5->3, 4, 5.5->6
        [5, 3, 5, 6, 7],  # t=2: 3.25->3, 4.5->5, 5.75->6
        [6, 4, 5, 6, 7],  # t=3: 4, 5, 6
        [7, 5, 6, 6, 7],  # t=4: 4.75->5, 5.5->6, 6.25->6
        [7, 6, 6, 7, 7],  # t=5: 5.5->6, 6, 6.5->7
        [7, 6, 7, 7, 7],  # t=6: 6.25->6, 6.5->7, 6.75->7
        [7, 7, 7, 7, 7],  # t=7: nothing left
    ]
    # Valid iff anchor and target lie on the same side of the break (t < 5 needs target < 5).
    expected_valid = [
        [1, 1, 1, 0, 0],
        [1, 1, 1, 0, 0],
        [0, 1, 0, 0, 0],
        [0, 1, 0, 0, 0],
        [0, 0, 0, 0, 0],
        [1, 1, 1, 1, 1],
        [1, 1, 1, 1, 1],
        [1, 1, 1, 1, 1],
    ]
    assert table["t"].tolist() == [t for t in range(8) for _ in range(5)]
    assert table["horizon"].tolist() == ["local", "0.25", "0.5", "0.75", "1.0"] * 8
    assert table["target_t"].reshape(8, 5).tolist() == expected_targets
    assert table["valid"].reshape(8, 5).astype(int).tolist() == expected_valid


def test_paired_target_table_masks_a_pair_that_returns_to_its_segment_id():
    # ids A B A: anchor 0 and target 2 share an id but a B step lies between them.
    table = paired_target_table(np.array([0, 1, 0]), delta=2, fractions=(1.0,))
    assert table["target_t"].tolist() == [2, 2, 2, 2, 2, 2]
    assert table["valid"].tolist() == [False, False, False, False, True, True]


def test_valid_chunk_mask_segment_break_and_episode_end():
    # L = 8, break at 5, H = 3: t=3 spans 3..5 and t=4 spans 4..6 (cross); t=6, 7 run past the end.
    segments = np.array([0, 0, 0, 0, 0, 1, 1, 1])
    expected = [True, True, True, False, False, True, False, False]
    assert valid_chunk_mask(segments, horizon=3).tolist() == expected
    assert not valid_chunk_mask(segments, horizon=3, censored=True).any()


def test_valid_chunk_mask_default_horizon_on_25_steps():
    # t + 20 <= 25 holds for t = 0..5 only.
    assert valid_chunk_mask(np.zeros(25, dtype=int)).tolist() == [True] * 6 + [False] * 19
    # An episode shorter than H has no complete chunk.
    assert not valid_chunk_mask(np.zeros(5, dtype=int)).any()


def test_action_chunk_pads_by_replicating_the_last_action():
    actions = np.arange(4)[:, None] * np.ones((1, 7))  # action i is all i
    chunk, mask = action_chunk(actions, t=2, horizon=3)
    # steps 2, 3, then 4 is past the end -> repeats action 3, masked out
    assert chunk[:, 0].tolist() == [2.0, 3.0, 3.0]
    assert chunk.shape == (3, 7)
    assert mask.tolist() == [True, True, False]
    with pytest.raises(ValueError):
        action_chunk(actions, t=4, horizon=3)
