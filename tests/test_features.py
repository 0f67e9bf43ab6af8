import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from safetensors.torch import load_file

from pave_core.artifacts import open_artifact
from pave_core.episodes.manifest import episode_file, read_manifest
from pave_core.episodes.mcap_episode import Episode, read_episode
from pave_core.features import (ENCODER_FILE, FEATURES_FILE, FRAMES_FILE, TARGETS_INDEX_FILE, build_encoder,
                                encode_collection, load_encoder, observation_segments, shift_frames)
from pave_core.models.config import VJEPA2EncoderConfig
from tests.fakes import FakeEnvSpec
from tests.test_collect import JOBS, _collect

torch.set_num_threads(1)


def _episode(sources, versions):
    return Episode(meta=None, images={}, proprio=np.zeros((len(sources) + 1, 9)), object_pos=None,
                   actions=np.zeros((len(sources), 7)), action_source=sources, policy_version=versions,
                   rewards=None, success=None, image_steps=np.arange(len(sources) + 1))


def test_observation_segments_follow_provenance_of_the_action_taken():
    episode = _episode(["policy", "policy", "correction", "correction", "policy"], ["a"] * 5)
    assert observation_segments(episode).tolist() == [0, 0, 1, 1, 2, 2]
    episode = _episode(["policy"] * 3, ["a", "b", "b"])
    assert observation_segments(episode).tolist() == [0, 1, 1, 1]


@pytest.fixture(scope="module")
def encoded(tmp_path_factory):
    root = tmp_path_factory.mktemp("features")
    collection = open_artifact(_collect(root / "demo", env=FakeEnvSpec(image_size=64), jobs=JOBS[:3]))
    rows = list(read_manifest(collection, "demo").iter_rows(named=True))
    encoder = build_encoder(VJEPA2EncoderConfig(), init_seed=0)
    (root / "out").mkdir()
    counts = encode_collection(collection, rows, encoder, root / "out", local_offset=2,
                               fractions=(0.5, 1.0), batch_size=4)
    return collection, rows, encoder, root / "out", counts


def test_one_row_per_anchor_and_per_pair(encoded):
    collection, rows, encoder, out, counts = encoded
    lengths = [row["length"] for row in rows]  # fake episodes: 3, 4, 5 steps
    frames = pq.read_table(out / FRAMES_FILE)
    index = pq.read_table(out / TARGETS_INDEX_FILE)
    tensors = load_file(out / FEATURES_FILE)
    assert counts["anchors"] == sum(lengths) == frames.num_rows == tensors["current"].shape[0]
    assert index.num_rows == 3 * sum(lengths)  # local + two fractions per anchor
    assert tensors["current"].shape[1:] == (encoder.cfg.num_visual_tokens, encoder.cfg.hidden_size)
    assert tensors["current"].dtype == torch.float16
    assert sorted(set(index["horizon"].to_pylist())) == ["0.5", "1.0", "local"]


def test_cached_tensors_are_the_encoder_outputs(encoded):
    collection, rows, encoder, out, _ = encoded
    episode = read_episode(episode_file(collection, rows[1]))  # 4 steps, T = 4
    g, w = (torch.from_numpy(episode.images[v]) for v in ("global", "wrist"))
    frames = pq.read_table(out / FRAMES_FILE).to_pylist()
    index = pq.read_table(out / TARGETS_INDEX_FILE).to_pylist()
    tensors = load_file(out / FEATURES_FILE)
    frame = next(f for f in frames if f["episode_id"] == rows[1]["episode_id"] and f["t"] == 1)
    torch.testing.assert_close(tensors["current"][frame["feature_row"]],
                               encoder.encode_current(g[1:2], w[1:2])[0].half())
    pair = next(r for r in index if r["episode_id"] == rows[1]["episode_id"] and r["t"] == 1
                and r["horizon"] == "local")
    assert pair["target_t"] == 3 and pair["valid"]  # min(1 + 2, 4)
    torch.testing.assert_close(tensors["targets"][pair["target_row"]],
                               encoder.encode_pair((g[1:2], w[1:2]), (g[3:4], w[3:4]))[0].half())


def test_encoder_weights_travel_with_the_features(encoded):
    _, _, encoder, out, _ = encoded
    reloaded = load_encoder(VJEPA2EncoderConfig(), out / ENCODER_FILE)
    image = torch.randint(0, 256, (1, 64, 64, 3), dtype=torch.uint8)
    torch.testing.assert_close(reloaded.encode_current(image, image), encoder.encode_current(image, image))


def test_shift_frames_moves_each_frame_within_range_and_replicates_edges():
    frames = torch.arange(2 * 8 * 8 * 3, dtype=torch.int64).reshape(2, 8, 8, 3).repeat(8, 1, 1, 1)
    shifted = shift_frames(frames, pixels=2, generator=torch.Generator().manual_seed(0))
    seen = set()
    for original, moved in zip(frames, shifted):
        matches = [(dy, dx) for dy in range(-2, 3) for dx in range(-2, 3)
                   if torch.equal(moved, original[(torch.arange(8) + dy).clamp(0, 7)][:, (torch.arange(8) + dx).clamp(0, 7)])]
        assert len(matches) == 1
        seen.add(matches[0])
    assert len(seen) > 1  # offsets are drawn per frame


def test_shifted_copies_are_encodings_of_shifted_frames_and_reproducible(encoded, tmp_path):
    collection, rows, encoder, clean_out, _ = encoded
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        encode_collection(collection, rows, encoder, tmp_path / name, local_offset=2, fractions=(0.5, 1.0),
                          batch_size=4, shift_copies=2, shift_pixels=4)
    assert (tmp_path / "a" / FEATURES_FILE).read_bytes() == (tmp_path / "b" / FEATURES_FILE).read_bytes()
    tensors, clean = load_file(tmp_path / "a" / FEATURES_FILE), load_file(clean_out / FEATURES_FILE)
    torch.testing.assert_close(tensors["current"], clean["current"])  # the clean encoding is untouched
    assert tensors["current_shifted"].shape == (len(clean["current"]), 2, *clean["current"].shape[1:])
    assert not torch.equal(tensors["current_shifted"][:, 0], tensors["current"])
    assert not torch.equal(tensors["current_shifted"][:, 0], tensors["current_shifted"][:, 1])


def test_a_single_image_encoder_caches_frames_and_forms_its_targets_when_gathered(tmp_path, encoded):
    from pave_core.artifacts import ArtifactWriter
    from pave_core.features import PairedTargets, concat_targets, load_features
    from pave_core.models.config import Dinov2EncoderConfig

    collection, rows, _, _, _ = encoded
    tiny = Dinov2EncoderConfig(image_size=28, hidden_size=128, num_hidden_layers=2, num_attention_heads=2)
    encoder = build_encoder(tiny, init_seed=0)
    with ArtifactWriter(tmp_path / "f", kind="features", stage="encode", round=0, config_hash="c") as out:
        counts = encode_collection(collection, rows, encoder, out, local_offset=2, fractions=(0.5, 1.0), batch_size=4)
    features = load_features(open_artifact(tmp_path / "f"))
    lengths = [row["length"] for row in rows]
    assert counts["anchors"] == sum(lengths) == features.frames.num_rows
    assert len(features.current) == sum(lengths) + len(rows)  # each episode's last observation too
    assert isinstance(features.targets, PairedTargets) and len(features.targets) == counts["targets"]
    episode = read_episode(episode_file(collection, rows[1]))
    g, w = (torch.from_numpy(episode.images[v]) for v in ("global", "wrist"))
    pair = next(r for r in features.targets_index.to_pylist() if r["episode_id"] == rows[1]["episode_id"]
                and r["t"] == 3 and r["horizon"] == "1.0")
    assert pair["target_t"] == 4  # T = 4: the last observation, which is no anchor
    expected = encoder.encode_pair((g[3:4], w[3:4]), (g[4:5], w[4:5]))[0]
    torch.testing.assert_close(features.targets[torch.tensor([pair["target_row"]])][0], expected, atol=2e-2, rtol=1e-2)
    both = concat_targets([features.targets, features.targets])
    row = torch.tensor([len(features.targets) + pair["target_row"]])
    assert len(both) == 2 * len(features.targets) and torch.equal(both[row], features.targets[torch.tensor([pair["target_row"]])])
    with pytest.raises(ValueError, match="cannot train together"):
        concat_targets([features.targets, torch.zeros(1, 8, 128)])
