"""A byte-level BPE tokenizer trained in a blink on a few task prompts: the offline stand-in for a VLA's Hub
tokenizer in the tiny test bases (SmolVLA's SmolVLM tokenizer, pi0 / pi0.5's PaliGemma tokenizer).

Byte-level, so any text (task strings, pi0.5's discretized state) tokenizes; the vocabulary is small, so the
embedding of a tiny base stays small.
"""

from __future__ import annotations

from typing import Any

#: the prompts the merges are learned from: LIBERO-Elegant and jiti_reach task strings
TASK_PROMPTS = (
    "pick up the ketchup and place it in the basket",
    "put the bowl on the plate",
    "reach the red target",
    "push the plate to the front of the stove",
)


def train_tiny_tokenizer(
    special_tokens: list[str],
    *,
    bos_token: str,
    eos_token: str,
    pad_token: str,
    extra_special_tokens: dict[str, str] | None = None,
    corpus: tuple[str, ...] = TASK_PROMPTS,
    vocab_size: int = 512,
) -> Any:
    """A `PreTrainedTokenizerFast` with byte-level BPE merges learned from `corpus` (deterministic: same arguments,
    same tokenizer). `special_tokens` must list every named token (bos / eos / pad and the extra ones)."""
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
    from transformers import PreTrainedTokenizerFast

    raw = Tokenizer(models.BPE(unk_token=None))
    raw.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    raw.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(
        vocab_size=vocab_size,
        special_tokens=special_tokens,
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        show_progress=False,
    )
    raw.train_from_iterator(list(corpus), trainer=trainer)
    return PreTrainedTokenizerFast(
        tokenizer_object=raw,
        bos_token=bos_token,
        eos_token=eos_token,
        pad_token=pad_token,
        extra_special_tokens=dict(extra_special_tokens or {}),
    )
