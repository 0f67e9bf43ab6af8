import pytest

from pave_core.episodes.splits import (SPLIT_BLOCK, SPLITS, SplitIsolationError, check_split,
                                       init_state_ids, split_of)


def test_splits_never_share_an_initial_state():
    allotted = {split: set(init_state_ids(split, 500)) for split in SPLITS}
    for a in SPLITS:
        assert all(split_of(i) == a for i in allotted[a])
        for b in SPLITS:
            if a != b:
                assert not allotted[a] & allotted[b]


def test_offsets_and_bounds():
    assert init_state_ids("evolution", 2, offset=3) == [SPLIT_BLOCK + 3, SPLIT_BLOCK + 4]
    with pytest.raises(ValueError, match="do not fit"):
        init_state_ids("demo", 2, offset=SPLIT_BLOCK - 1)
    with pytest.raises(ValueError, match="unknown split"):
        init_state_ids("train", 1)
    with pytest.raises(SplitIsolationError):
        split_of(len(SPLITS) * SPLIT_BLOCK)


def _row(split, state):
    return {"episode_id": f"e{state}", "split": split, "init_state_id": state}


def test_reader_refuses_other_splits_and_mislabelled_rows():
    held = init_state_ids("heldout", 1)[0]
    check_split([_row("demo", 0), _row("demo", 1)], "demo", "m.parquet")
    with pytest.raises(SplitIsolationError, match="m.parquet: episode e.* is from split 'heldout'"):
        check_split([_row("demo", 0), _row("heldout", held)], "demo", "m.parquet")
    with pytest.raises(SplitIsolationError, match="says split 'demo' but .* belongs to 'heldout'"):
        check_split([_row("demo", held)], {"demo", "heldout"}, "m.parquet")
