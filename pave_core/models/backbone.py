"""Frozen projector P and the LoRA-adapted Qwen2 predictor Q_theta (paper eq. 1)."""

from __future__ import annotations

import torch
from torch import Tensor, nn
from transformers import Qwen2Config, Qwen2Model

from pave_core.models.config import BackboneConfig, require_matching
from pave_core.models.seeding import ActorSeeds, seeded


def _build_qwen(cfg: BackboneConfig, load_pretrained: bool) -> Qwen2Model:
    if cfg.pretrained_path is None or not load_pretrained:
        return Qwen2Model(cfg.to_hf())
    local = Qwen2Config.from_pretrained(cfg.pretrained_path, local_files_only=True)
    require_matching(local, cfg.size_fields(), "Qwen2")
    # A Qwen2ForCausalLM checkpoint loads into Qwen2Model (the "model." prefix is stripped); the
    # LM head is unused because the actor reads hidden states only.
    return Qwen2Model.from_pretrained(cfg.pretrained_path, local_files_only=True, use_cache=False)


class WorldActionBackbone(nn.Module):
    """Builds [w_0; P(E(o_t)); w_{1:L}; c_t; q^a_{1:P}] and returns (V_t, M_t)."""

    def __init__(
        self, cfg: BackboneConfig, visual_dim: int, num_placeholders: int, load_pretrained: bool = True,
        seeds: ActorSeeds | None = None,
    ) -> None:
        """``seeds``: the frozen projector and Qwen base are drawn from ``seeds.frozen``, the LoRA
        adapters and placeholders from ``seeds.trainable``; None draws all from torch's RNG as is."""
        super().__init__()
        frozen, trainable = seeds if seeds is not None else (None, None)
        with seeded(frozen, "backbone"):
            # Frozen, as in the paper: the visual interface to Qwen is fixed and only LoRA adapts.
            self.projector = nn.Linear(visual_dim, cfg.hidden_size).requires_grad_(False)
            qwen = _build_qwen(cfg, load_pretrained)
        # imported here: peft's import loads transformers' Bloom model (about 4 s), which every
        # stage that never builds an actor (pool, advantages, relabel, report) would pay
        from peft import LoraConfig, get_peft_model

        lora = LoraConfig(
            r=cfg.lora_rank,
            lora_alpha=cfg.lora_alpha,
            lora_dropout=cfg.lora_dropout,
            target_modules=list(cfg.lora_target_modules),
        )
        with seeded(trainable, "lora"):
            # get_peft_model freezes every base weight (token embeddings included) and adds LoRA.
            self.qwen = get_peft_model(qwen, lora)
            # Same scale as Qwen's own embedding init, so placeholders start like ordinary tokens.
            self.placeholders = nn.Parameter(torch.randn(num_placeholders, cfg.hidden_size) * 0.02)

    def _hidden(self, visual_tokens: Tensor, prompt_ids: Tensor, prompt_mask: Tensor) -> Tensor:
        """Last hidden states of the whole sequence (B, 1 + N_v + L - 1 + P, d_l)."""
        batch, num_visual = visual_tokens.shape[:2]
        num_placeholders = self.placeholders.shape[0]
        text = self.qwen.get_input_embeddings()(prompt_ids)
        embeds = torch.cat(
            [
                text[:, :1],
                self.projector(visual_tokens),
                text[:, 1:],
                self.placeholders.expand(batch, -1, -1),
            ],
            dim=1,
        )
        ones = prompt_mask.new_ones
        mask = torch.cat([ones(batch, 1 + num_visual), prompt_mask[:, 1:], ones(batch, num_placeholders)], dim=1)
        # Text padding sits between the prompt and the placeholders, so visual tokens and
        # placeholders keep fixed indices; positions skip the padding, making a padded prompt
        # give exactly the hidden states of the unpadded one.
        positions = (mask.cumsum(dim=1) - 1).clamp(min=0)
        return self.qwen(inputs_embeds=embeds, attention_mask=mask, position_ids=positions).last_hidden_state

    def forward(self, visual_tokens: Tensor, prompt_ids: Tensor, prompt_mask: Tensor) -> tuple[Tensor, Tensor]:
        """visual (B,N_v,d_v), prompt ids/mask (B,L) right-padded -> V_t (B,N_v,d_l), M_t (B,P,d_l)."""
        num_visual, num_placeholders = visual_tokens.shape[1], self.placeholders.shape[0]
        hidden = self._hidden(visual_tokens, prompt_ids, prompt_mask)
        return hidden[:, 1 : 1 + num_visual], hidden[:, -num_placeholders:]

    def state_tokens(self, visual_tokens: Tensor, prompt_ids: Tensor, prompt_mask: Tensor) -> Tensor:
        """The critic's view of s_t = (o_t, l): V_t and, last, the hidden state of the prompt's last
        real token (B, N_v + 1, d_l). Under the causal mask the visual positions see only w_0 of
        the instruction; that last token has read all of it after the visual tokens."""
        num_visual = visual_tokens.shape[1]
        hidden = self._hidden(visual_tokens, prompt_ids, prompt_mask)
        # w_0 sits before the visual tokens, w_1.. after them: the last real token's index
        lengths = prompt_mask.sum(dim=1)
        last = torch.where(lengths > 1, num_visual + lengths - 1, torch.zeros_like(lengths))
        text_state = hidden[torch.arange(hidden.shape[0]), last]
        return torch.cat([hidden[:, 1 : 1 + num_visual], text_state[:, None]], dim=1)
