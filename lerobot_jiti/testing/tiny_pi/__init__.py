"""Tiny, fully offline pi0 and pi0.5: LeRobot's own PI0Policy / PI05Policy at a few hundred thousand parameters.

LeRobot 0.6 builds pi0 / pi0.5 only at the published sizes (PaliGemma gemma_2b + a gemma_300m action expert,
SigLIP So400m, a 257 152-token vocabulary: ~3.5 B parameters) and its processors fetch the PaliGemma tokenizer
from the Hub. The `pi05_tiny` / `pi0_tiny` policy types here are subclasses that change nothing but that:
their config carries the sizes (`TinyPaliGemmaSizes`) and a local tokenizer folder; their policy builds LeRobot's
model inside `lerobot_compat.pi_model_sizes` (the one place that reaches LeRobot's size constants); their
processors are LeRobot's own factories with the tokenizer loaded from that folder. Every layer, mask, prefix pass
and denoising step is LeRobot's code, so what a test shows on them holds for the real pi0 / pi0.5.

`lerobot-jiti-make-tiny-pi` writes one (weights and processors saved as lerobot-train saves them).
"""
