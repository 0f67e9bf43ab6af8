"""Prompt text: task instruction plus the advantage phrase (paper section 3.3), and its tokenizer.

Both presets go through one Hugging Face tokenizer interface: the CPU default builds a word-level
tokenizer from the instructions it will see; the paper preset loads Qwen2.5's from a local dir.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import torch
from tokenizers import Tokenizer, models, normalizers, pre_tokenizers
from transformers import AutoTokenizer, PreTrainedTokenizerBase, PreTrainedTokenizerFast

# c_t: the behaviour-quality condition; "null" adds no phrase (label dropout and unlabeled data).
Condition = Literal["positive", "negative", "null"]
ADVANTAGE_PHRASES: dict[Condition, str] = {
    "positive": "Advantage: positive",
    "negative": "Advantage: negative",
    "null": "",
}
_PAD, _UNK = "[PAD]", "[UNK]"


def format_prompt(instruction: str, condition: Condition) -> str:
    """The instruction followed by the advantage phrase, or the bare instruction for null."""
    instruction = instruction.strip()
    if not instruction:
        # w_0, the first text token, must exist: it opens the sequence before the visual tokens.
        raise ValueError("empty task instruction")
    return f"{instruction} {ADVANTAGE_PHRASES[condition]}".strip()


def build_word_tokenizer(
    instructions: Sequence[str], max_vocab: int, extra: Sequence[str] = ()
) -> PreTrainedTokenizerFast:
    """Word-level tokenizer over the given instructions plus the advantage phrases.

    Deterministic: the vocabulary is the sorted set of lower-cased words and punctuation, after
    [PAD]=0 and [UNK]=1, so the same instructions always give the same ids. The words of ``extra``
    that are not already there follow, sorted: adding instructions there (a new task family) leaves
    every earlier word's id as it was.
    """
    normalizer = normalizers.Lowercase()
    pre_tokenizer = pre_tokenizers.Whitespace()

    def pieces(texts: Sequence[str]) -> set[str]:
        return {piece for text in texts for piece, _ in pre_tokenizer.pre_tokenize_str(normalizer.normalize_str(text))}

    words = sorted(pieces([*instructions, *ADVANTAGE_PHRASES.values()]))
    words += sorted(pieces(extra) - set(words))
    vocab = {_PAD: 0, _UNK: 1} | {word: i + 2 for i, word in enumerate(words)}
    if len(vocab) > max_vocab:
        raise ValueError(f"word vocabulary of {len(vocab)} exceeds the backbone's vocab_size {max_vocab}")
    core = Tokenizer(models.WordLevel(vocab=vocab, unk_token=_UNK))
    core.normalizer = normalizer
    core.pre_tokenizer = pre_tokenizer
    return PreTrainedTokenizerFast(tokenizer_object=core, pad_token=_PAD, unk_token=_UNK)


def load_tokenizer(local_dir: str | Path) -> PreTrainedTokenizerBase:
    """A tokenizer saved by `save_pretrained` (ours) or a local Qwen2.5 directory."""
    return AutoTokenizer.from_pretrained(str(local_dir), local_files_only=True)


def tokenize_prompts(
    tokenizer: PreTrainedTokenizerBase, instructions: Sequence[str], conditions: Sequence[Condition]
) -> tuple[torch.Tensor, torch.Tensor]:
    """(prompt_ids, prompt_mask), each (B, L), right-padded to the longest prompt in the batch."""
    prompts = [format_prompt(i, c) for i, c in zip(instructions, conditions, strict=True)]
    encoded = tokenizer(prompts, padding=True, padding_side="right", add_special_tokens=False, return_tensors="pt")
    return encoded["input_ids"], encoded["attention_mask"]
