"""The Elegance Critic: Q(state features, action chunk[:K]) with an ensemble of Q heads.

    features (B, F) --refinement head--> state embedding (B, E)
    [embedding, flatten(chunk[:, :, :K])] --Q head_e--> q_e (B, N),  e = 1..ensemble_size

Refinement heads: "mlp" (LayerNorm + MLP), or "vlm": the features are linearly projected into T tokens
and refined by a small language model (the paper: SmolVLM2-256M over SmolVLA features), mean-pooled.
Selection uses the minimum over the ensemble (twin-Q pessimism).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn
from torch.func import functional_call


def mlp(in_dim: int, hidden_dims: Sequence[int], out_dim: int, layer_norm: bool) -> nn.Sequential:
    """Linear -> [LayerNorm] -> ReLU blocks, then a linear output layer."""
    layers: list[nn.Module] = []
    for width in hidden_dims:
        layers.append(nn.Linear(in_dim, width))
        if layer_norm:
            layers.append(nn.LayerNorm(width))
        layers.append(nn.ReLU())
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class MLPRefinement(nn.Module):
    """(B, F) -> (B, E): LayerNorm on the raw frozen features, then a one-hidden-layer MLP."""

    def __init__(self, feature_dim: int, embedding_dim: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.LayerNorm(feature_dim),
            nn.Linear(feature_dim, embedding_dim),
            nn.ReLU(),
            nn.Linear(embedding_dim, embedding_dim),
        )
        self.output_dim = embedding_dim

    def forward(self, features: Tensor) -> Tensor:
        return self.net(features)


class LanguageModelRefinement(nn.Module):
    """(B, F) -> (B, H): project features into T tokens, run a small language model, mean-pool.

    Args:
        model_name_or_path: local folder or Hub id of a transformers model; for vision-language models
            (SmolVLM) only the text backbone is used.
        feature_dim: F.
        num_tokens: T.
    """

    def __init__(self, model_name_or_path: str, feature_dim: int, num_tokens: int):
        super().__init__()
        from transformers import AutoModel

        try:
            model = AutoModel.from_pretrained(model_name_or_path)
        except (OSError, ValueError) as err:  # missing files / unrecognised config
            raise ValueError(
                f"cannot load the critic refinement model {model_name_or_path!r}: {err}. Pass a local folder "
                "or a reachable Hub id with --policy.critic_refinement_model"
            ) from err
        self.backbone = getattr(model, "text_model", None) or getattr(model, "language_model", None) or model
        hidden = int(self.backbone.config.hidden_size)
        self.num_tokens = num_tokens
        self.projection = nn.Linear(feature_dim, num_tokens * hidden)
        self.norm = nn.LayerNorm(feature_dim)
        self.output_dim = hidden

    def forward(self, features: Tensor) -> Tensor:
        batch_size = features.shape[0]
        tokens = self.projection(self.norm(features)).view(batch_size, self.num_tokens, -1)
        dtype = next(self.backbone.parameters()).dtype
        hidden = self.backbone(inputs_embeds=tokens.to(dtype)).last_hidden_state
        return hidden.float().mean(dim=1)


class EleganceCritic(nn.Module):
    """Ensemble Q(s, A) over the first K rows of action chunks.

    Args:
        feature_dim: F, size of the state features.
        action_dim: D.
        chunk_length: K, rows of each chunk scored.
        hidden_dims: hidden sizes of each Q head.
        ensemble_size: number of Q heads.
        layer_norm: LayerNorm inside the Q heads.
        refinement: "mlp" or "vlm".
        state_embedding_dim: E for the "mlp" refinement.
        refinement_model: model id for the "vlm" refinement.
        refinement_tokens: T for the "vlm" refinement.
    """

    def __init__(
        self,
        feature_dim: int,
        action_dim: int,
        chunk_length: int,
        hidden_dims: Sequence[int] = (256, 256),
        ensemble_size: int = 2,
        layer_norm: bool = True,
        refinement: str = "mlp",
        state_embedding_dim: int = 256,
        refinement_model: str | None = None,
        refinement_tokens: int = 4,
    ):
        super().__init__()
        self.feature_dim = feature_dim
        self.action_dim = action_dim
        self.chunk_length = chunk_length
        if refinement == "vlm":
            if not refinement_model:
                raise ValueError("the vlm refinement head needs refinement_model")
            self.refinement: nn.Module = LanguageModelRefinement(
                refinement_model, feature_dim, refinement_tokens
            )
        else:
            self.refinement = MLPRefinement(feature_dim, state_embedding_dim)
        in_dim = self.refinement.output_dim + chunk_length * action_dim
        self.q_heads = nn.ModuleList(
            mlp(in_dim, hidden_dims, 1, layer_norm) for _ in range(ensemble_size)
        )

    def encode_state(self, features: Tensor) -> Tensor:
        """(B, F) -> (B, E) state embedding, computed once per decision and reused for every candidate."""
        if features.ndim != 2 or features.shape[1] != self.feature_dim:
            raise ValueError(
                f"critic expects features shaped (B, {self.feature_dim}), got {tuple(features.shape)}"
            )
        return self.refinement(features.float())

    def q_from_embedding(self, state_embedding: Tensor, chunks: Tensor, frozen: bool = False) -> Tensor:
        """Q of every head.

        Args:
            state_embedding: (B, E).
            chunks: (B, N, H, D) normalized action chunks, H >= K; only rows [:K] are scored.
            frozen: evaluate the heads with detached parameters, so gradients reach only `chunks` (the
                actor's loss must not train the critic).

        Returns:
            (ensemble_size, B, N).
        """
        if chunks.ndim != 4 or chunks.shape[-1] != self.action_dim or chunks.shape[2] < self.chunk_length:
            raise ValueError(
                f"critic expects chunks shaped (B, N, >={self.chunk_length}, {self.action_dim}), "
                f"got {tuple(chunks.shape)}"
            )
        batch_size, num = chunks.shape[:2]
        flat = chunks[:, :, : self.chunk_length].reshape(batch_size, num, -1).float()
        state = state_embedding.unsqueeze(1).expand(batch_size, num, state_embedding.shape[-1])
        inputs = torch.cat([state, flat], dim=-1)
        if frozen:
            return torch.stack(
                [
                    functional_call(head, {n: p.detach() for n, p in head.named_parameters()}, (inputs,)).squeeze(-1)
                    for head in self.q_heads
                ],
                dim=0,
            )
        return torch.stack([head(inputs).squeeze(-1) for head in self.q_heads], dim=0)

    def forward(self, features: Tensor, chunks: Tensor) -> Tensor:
        """(B, F), (B, N, H, D) -> (ensemble_size, B, N)."""
        return self.q_from_embedding(self.encode_state(features), chunks)

    def score(self, features: Tensor, chunks: Tensor) -> Tensor:
        """(B, F), (B, N, H, D) -> (B, N): the ensemble minimum, used for selection."""
        return self.forward(features, chunks).min(dim=0).values
