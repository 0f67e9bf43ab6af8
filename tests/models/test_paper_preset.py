"""Paper preset (Table 1) built on the meta device: shapes and counts, nothing allocated."""

import torch

from pave_core.models import ActorConfig, WorldActionActor, parameter_counts, sample_actions
from pave_core.models.config import actor_config_from_params


def test_paper_preset_shapes_and_counts():
    config = ActorConfig.paper()
    with torch.device("meta"):
        actor = WorldActionActor(config)
    assert all(p.is_meta for p in actor.parameters())
    assert config.encoder.num_visual_tokens == 1152  # 2 views x 24 x 24
    assert actor.encoder.vit.embeddings.patch_embeddings.proj.weight.shape == (1024, 3, 2, 16, 16)
    assert len(actor.encoder.vit.layer) == 24
    assert actor.backbone.projector.weight.shape == (896, 1024)
    qwen = actor.backbone.qwen.get_base_model()
    assert qwen.embed_tokens.weight.shape == (151936, 896) and len(qwen.layers) == 24
    attn = qwen.layers[0].self_attn
    assert attn.q_proj.lora_A["default"].weight.shape == (32, 896)
    assert attn.k_proj.base_layer.weight.shape == (128, 896)  # 2 KV heads x 64
    assert attn.q_proj.scaling["default"] == 2.0  # alpha 64 / rank 32
    assert actor.backbone.placeholders.shape == (64, 896)
    assert len(actor.action_expert.blocks) == 16
    assert actor.mh_predictor.horizon_embedding.shape == (4, 896)
    assert actor.mh_predictor.mlp[-1].weight.shape == (1024, 1024)

    counts = parameter_counts(actor)
    assert counts["qwen_base"] == 494_032_768  # Qwen2.5-0.5B
    assert 300e6 < counts["encoder"] < 310e6  # ViT-L/16
    assert abs(counts["online"] - 1.29e9) < 0.01e9  # Table 5
    assert 0 < counts["offline_only"] < 4.63e6  # Table 5's extras include the critic head too


def test_sample_actions_shape(actor, config):
    actor.eval()
    placeholders = torch.randn(1, config.num_placeholders, config.backbone.hidden_size)
    chunk = sample_actions(actor.action_expert, placeholders, torch.randn(1, config.proprio_dim), num_steps=4)
    assert chunk.shape == (1, 20, 7)


def test_paper_preset_with_the_papers_vjepa2_1_encoder():
    config = actor_config_from_params("paper", encoder="vjepa2_1", local_offset=31, fractions=(0.25, 0.5, 0.75, 1.0))
    with torch.device("meta"):
        actor = WorldActionActor(config)
    assert config.encoder.kind == "vjepa2_1" and config.encoder.num_visual_tokens == 1152  # 2 views x 24 x 24
    assert actor.encoder.vit.patch_embed.proj.weight.shape == (1024, 3, 2, 16, 16)  # the two-frame tubelet
    assert actor.encoder.vit.patch_embed_img.proj.weight.shape == (1024, 3, 1, 16, 16)  # 2.1's image path
    assert len(actor.encoder.vit.blocks) == 24
    counts = parameter_counts(actor)
    # ViT-L/16 of 2.1: tests/models/test_vjepa2_1.py derives its 304,680,960 by hand; V-JEPA 2's ViT-L
    # is 303,885,312, so the online total is 795,648 (the image path's patch embedding, the
    # hierarchical norms, the modality embeddings) above the V-JEPA 2 preset's
    assert counts["encoder"] == 304_680_960
    assert counts["online"] == 1_291_211_783
    assert abs(counts["online"] - 1.29e9) < 0.01e9  # Table 5
