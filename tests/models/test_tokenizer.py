"""Prompt formatting and the deterministic word-level tokenizer."""

import pytest

from pave_core.models import build_word_tokenizer, format_prompt, load_tokenizer, tokenize_prompts


def test_prompt_text():
    assert format_prompt("lift the cube", "positive") == "lift the cube Advantage: positive"
    assert format_prompt("lift the cube", "negative") == "lift the cube Advantage: negative"
    assert format_prompt("lift the cube ", "null") == "lift the cube"
    with pytest.raises(ValueError):
        format_prompt("  ", "null")


def test_word_tokenizer_is_deterministic_and_round_trips(tmp_path):
    instructions = ["Lift the cube", "open the drawer"]
    first = build_word_tokenizer(instructions, max_vocab=64)
    assert first.get_vocab() == build_word_tokenizer(list(reversed(instructions)), max_vocab=64).get_vocab()
    first.save_pretrained(tmp_path)
    assert (tmp_path / "tokenizer.json").is_file()
    ids, mask = tokenize_prompts(first, ["lift the cube", "open"], ["positive", "null"])
    ids2, mask2 = tokenize_prompts(load_tokenizer(tmp_path), ["lift the cube", "open"], ["positive", "null"])
    assert ids.equal(ids2) and mask.equal(mask2)
    assert mask.tolist() == [[1] * 6, [1, 0, 0, 0, 0, 0]]  # right-padded
    assert (ids == first.unk_token_id).sum() == 0


def test_vocab_overflow_is_refused():
    with pytest.raises(ValueError, match="vocab_size"):
        build_word_tokenizer(["a b c d e f g h"], max_vocab=8)


def test_extra_words_follow_and_leave_the_earlier_ids():
    base = build_word_tokenizer(["lift the red cube"], max_vocab=64).get_vocab()
    grown = build_word_tokenizer(["lift the red cube"], max_vocab=64, extra=["pick up the soup", "lift it"]).get_vocab()
    assert {w: grown[w] for w in base} == base
    assert sorted(set(grown) - set(base), key=grown.get) == ["it", "pick", "soup", "up"]


def test_the_actor_vocabulary_keeps_the_robosuite_ids():
    from pave_core.models import ActorConfig
    from pave_core.sim.tasks import TASKS
    from pave_core.train.actor import make_tokenizer

    robosuite = build_word_tokenizer([t.instruction for t in TASKS.values() if t.family == "robosuite"],
                                     max_vocab=1024).get_vocab()
    vocab = make_tokenizer(ActorConfig()).get_vocab()
    assert {w: vocab[w] for w in robosuite} == robosuite
    assert {"alphabet", "basket", "drawer"} <= set(vocab)  # LIBERO's instructions are not [UNK]
