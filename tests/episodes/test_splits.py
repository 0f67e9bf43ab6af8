import numpy as np
import pytest

from pave_core.episodes.splits import (SPLIT_BLOCK, SPLITS, SplitIsolationError, check_split, episode_id,
                                       episode_start, init_state_ids, split_of)
from pave_core.train.critic import episode_folds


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


def test_attempts_of_one_start_share_its_id_and_fold():
    ids = [episode_id(1, "Lift", 1_000_000 + state, attempt) for state in range(6) for attempt in range(3)]
    assert ids[:3] == ["r1-Lift-1000000", "r1-Lift-1000000-a1", "r1-Lift-1000000-a2"]
    assert {episode_start(e) for e in ids} == {episode_id(1, "Lift", 1_000_000 + state) for state in range(6)}
    folds = episode_folds(ids, 3)
    assert all(len(set(folds[3 * s:3 * s + 3])) == 1 for s in range(6))  # a start's attempts: one fold
    assert sorted(np.bincount(folds).tolist()) == [6, 6, 6]  # 2 starts of 3 attempts per fold
    singles = [episode_id(1, "Lift", 1_000_000 + state) for state in range(6)]
    assert episode_folds(singles, 3).tolist() == folds[::3].tolist()  # one attempt: the folds as before
