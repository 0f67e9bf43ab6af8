"""The PAVE world-action actor (paper section 3.1): eq. 12 training and deployment sampling."""

from __future__ import annotations

from pathlib import Path
from typing import NotRequired, TypedDict

import torch
from safetensors.torch import load_file, save_file
from torch import Tensor, nn

from pave_core.models.action_expert import (
    ActionExpert,
    TimeCondition,
    flow_interpolate,
    flow_matching_loss,
    sample_actions,
)
from pave_core.models.backbone import WorldActionBackbone
from pave_core.models.config import CONFIG_FILE, ActorConfig
from pave_core.models.encoders import frozen_encoder
from pave_core.models.predictors import LocalPredictor, MultiHorizonPredictor, masked_cosine_loss
from pave_core.models.seeding import ActorSeeds, seeded

WEIGHTS_FILE = "model.safetensors"


class ActorBatch(TypedDict):
    """One training batch. Visual features are cached frozen-encoder outputs, never raw images."""

    current_tokens: Tensor  # (B, N_v, d_v) E(o_t)
    prompt_ids: Tensor  # (B, L) instruction + advantage phrase, right-padded
    prompt_mask: Tensor  # (B, L) 1 on real tokens
    actions: Tensor  # (B, H, A) normalised action chunk a
    action_mask: Tensor  # (B, H) m^a: valid, provenance-consistent steps
    proprio: Tensor  # (B, proprio_dim) normalised q_t
    # Targets under a 0 mask are ignored but must be finite (fill them with zeros).
    local_targets: NotRequired[Tensor]  # (B, N_v, d_v) Y^delta = E_pair(o_t, o_{t+delta}); if lambda_local > 0
    local_mask: NotRequired[Tensor]  # (B,) m^delta
    mh_targets: NotRequired[Tensor]  # (B, K, N_v, d_v) Y_{t,k}; if lambda_mh > 0
    mh_mask: NotRequired[Tensor]  # (B, K) m_{t,k}
    # Flow noise eps and time tau drawn by the caller (absent: drawn here from torch's RNG).
    noise: NotRequired[Tensor]  # (B, H, A)
    tau: NotRequired[Tensor]  # (B,)
    # A data-parallel rank's batch is a shard of a global one: each loss is normalised by the sum of
    # its mask over the global batch (absent: over this batch), so the ranks' gradients add up to
    # the global batch's (pave_core/distributed.py).
    action_total: NotRequired[Tensor]
    local_total: NotRequired[Tensor]
    mh_total: NotRequired[Tensor]


def actor_loss(fm: Tensor, local: Tensor, mh: Tensor, lambda_local: float, lambda_mh: float) -> Tensor:
    """Paper eq. 12: L_actor = L_FM + lambda_local * L_local + lambda_MH * L_MH."""
    return fm + lambda_local * local + lambda_mh * mh


class WorldActionActor(nn.Module):
    """Frozen encoder -> frozen projector -> Qwen2 + LoRA -> flow DiT; predictors for training only."""

    def __init__(self, config: ActorConfig, load_pretrained: bool = True, seeds: ActorSeeds | None = None) -> None:
        """``seeds`` (model.init_seed, actor.seed): frozen parts from the first, trainable parts from
        the second, each from its own stream; None draws everything from torch's RNG as it is."""
        super().__init__()
        self.config = config
        d_v, d_l = config.encoder.hidden_size, config.backbone.hidden_size
        frozen, trainable = seeds if seeds is not None else (None, None)
        with seeded(frozen, "encoder"):
            self.encoder = frozen_encoder(config.encoder, load_pretrained)
        self.backbone = WorldActionBackbone(config.backbone, d_v, config.num_placeholders, load_pretrained, seeds)
        with seeded(trainable, "action_expert"):
            self.action_expert = ActionExpert(
                config.action_expert, config.chunk_size, config.action_dim, d_l, config.proprio_dim
            )
        # A branch whose weight is 0 is not built at all, so it costs nothing and is not counted.
        hidden = config.predictor_hidden_size
        with seeded(trainable, "predictors"):
            self.local_predictor = LocalPredictor(d_l, hidden, d_v) if config.lambda_local > 0 else None
            self.mh_predictor = (
                MultiHorizonPredictor(d_l, hidden, d_v, config.num_horizons) if config.lambda_mh > 0 else None
            )

    def flow_velocities(self, batch: ActorBatch) -> tuple[Tensor, Tensor, Tensor]:
        """The action expert's velocity u_theta(x_tau) and eq. 2's target a - eps for each chunk of
        ``batch``, with the backbone's visual hidden states (what the predictors read)."""
        visual, placeholders = self.backbone(self._visual_input(batch["current_tokens"]), batch["prompt_ids"],
                                             batch["prompt_mask"])
        # Padded steps still enter the DiT's self-attention through x_tau; zeroing them first keeps
        # their content (endpoint replicas, non-finite values) from leaking into valid steps.
        actions = torch.where(batch["action_mask"].bool().unsqueeze(-1), batch["actions"], 0.0)
        noise = batch["noise"] if "noise" in batch else torch.randn_like(actions)
        tau = batch["tau"] if "tau" in batch else torch.rand(actions.shape[0], device=actions.device,
                                                             dtype=actions.dtype)
        x_tau, target_velocity = flow_interpolate(actions, noise, tau)
        # Only M_t and q_t condition the action expert; predicted transition targets never do.
        return self.action_expert(x_tau, tau, placeholders, batch["proprio"]), target_velocity, visual

    def forward_train(self, batch: ActorBatch) -> dict[str, Tensor]:
        """eq. 12 on one batch; returns the total and its three terms (a skipped term is 0)."""
        velocity, target_velocity, visual = self.flow_velocities(batch)
        fm = flow_matching_loss(velocity, target_velocity, batch["action_mask"], batch.get("action_total"))
        zero = fm.new_zeros(())
        local = (
            masked_cosine_loss(self.local_predictor(visual), batch["local_targets"], batch["local_mask"],
                               batch.get("local_total"))
            if self.local_predictor is not None
            else zero
        )
        mh = (
            masked_cosine_loss(self.mh_predictor(visual), batch["mh_targets"], batch["mh_mask"],
                               batch.get("mh_total"))
            if self.mh_predictor is not None
            else zero
        )
        loss = actor_loss(fm, local, mh, self.config.lambda_local, self.config.lambda_mh)
        return {"loss": loss, "fm": fm.detach(), "local": local.detach(), "mh": mh.detach()}

    @torch.no_grad()
    def act(
        self,
        agentview: Tensor,
        wrist: Tensor,
        proprio: Tensor,
        prompt_ids: Tensor,
        prompt_mask: Tensor,
        noise: Tensor | None = None,
        time_conditions: list[TimeCondition] | None = None,
        guidance: float = 1.0,
    ) -> Tensor:
        """Deployment: uint8 views (B,H,W,3) -> normalised chunk (B, H, A).

        Encoder and backbone run once, then `num_flow_steps` Euler steps of the action expert;
        no predictor, paired-future encoding or critic is executed. Call `.eval()` first.
        With guidance w != 1 the prompts hold 2B rows, the conditional ones then the null ones, and
        the backbone reads both as one batch (``sample_actions``' guidance).
        """
        tokens = self._visual_input(self.encoder.encode_current(agentview, wrist))
        if guidance == 1.0:
            _, placeholders = self.backbone(tokens, prompt_ids, prompt_mask)
            return sample_actions(self.action_expert, placeholders, proprio, self.config.num_flow_steps, noise,
                                  time_conditions)
        _, both = self.backbone(torch.cat([tokens, tokens]), prompt_ids, prompt_mask)
        placeholders, null_placeholders = both.chunk(2)
        return sample_actions(self.action_expert, placeholders, proprio, self.config.num_flow_steps, noise,
                              time_conditions, null_placeholders, guidance)

    def _visual_input(self, tokens: Tensor) -> Tensor:
        # The blind control (proprio-only) keeps the architecture and sees constant visual tokens.
        return tokens if self.config.use_vision else torch.zeros_like(tokens)

    def trainable_parameters(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]


def _numel(module: nn.Module | None) -> int:
    return 0 if module is None else sum(p.numel() for p in module.parameters())


def parameter_counts(actor: WorldActionActor) -> dict[str, int]:
    """Table 5 columns: online parameters (run at deployment) vs offline-only extras.

    Works on meta-device modules, so the paper preset is counted without allocating it.
    """
    lora = sum(p.numel() for name, p in actor.backbone.qwen.named_parameters() if "lora_" in name)
    counts = {
        "encoder": _numel(actor.encoder),
        "projector": _numel(actor.backbone.projector),
        "qwen_base": _numel(actor.backbone.qwen) - lora,
        "lora": lora,
        "placeholders": actor.backbone.placeholders.numel(),
        "action_expert": _numel(actor.action_expert),
        "local_predictor": _numel(actor.local_predictor),
        "mh_predictor": _numel(actor.mh_predictor),
    }
    online = ("encoder", "projector", "qwen_base", "lora", "placeholders", "action_expert")
    counts["online"] = sum(counts[k] for k in online)
    counts["offline_only"] = counts["local_predictor"] + counts["mh_predictor"]
    return counts


def save_actor(actor: WorldActionActor, directory: str | Path) -> None:
    """Write config.json and every weight (frozen parts and LoRA included) to one safetensors file.

    The state dict is saved under the actor's own module names (LoRA as base_layer / lora_A /
    lora_B), and `load_actor` rebuilds the same peft-wrapped modules and loads strictly. Saving the
    peft base via get_base_model().save_pretrained() instead would write LoRA key names that a
    plain Qwen2Model reload ignores, silently re-initialising the adapters.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    (directory / CONFIG_FILE).write_text(actor.config.model_dump_json(indent=2))
    state = {name: tensor.detach().cpu().contiguous() for name, tensor in actor.state_dict().items()}
    save_file(state, directory / WEIGHTS_FILE)


def load_actor(directory: str | Path) -> WorldActionActor:
    """Rebuild an actor saved by `save_actor`; a missing or unexpected key is an error."""
    directory = Path(directory)
    config = ActorConfig.model_validate_json((directory / CONFIG_FILE).read_text())
    # Weights come from the checkpoint, so the config's pretrained paths are not read again.
    actor = WorldActionActor(config, load_pretrained=False)
    actor.load_state_dict(load_file(directory / WEIGHTS_FILE), strict=True)
    return actor
