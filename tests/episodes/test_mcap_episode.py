import dataclasses

import numpy as np
import pytest
from mcap.reader import make_reader

from pave_core.episodes.mcap_episode import (CorruptEpisodeError, EpisodeMeta, EpisodeWriter,
                                             read_episode, read_episode_meta)
from tests.fakes import FakeEnvSpec


def _meta(length, **kw):
    return EpisodeMeta(**{"episode_id": "r0-Lift-0000001", "task": "Lift", "instruction": "lift the cube",
                          "init_state_id": 1, "split": "demo", "round": 0, "policy_version": "expert",
                          "action_source": "expert", "outcome": "success", "length": length,
                          "config_hash": "c" * 64, "image_size": 8, **kw})


def _write_episode(path, steps=4, rendered=lambda t: True, image_steps=None):
    """``rendered(t)``: whether step t's observation has images; ``image_steps`` overrides the list
    the writer records (to make an inconsistent file)."""
    env = FakeEnvSpec().build("Lift")
    writer = EpisodeWriter(path)
    observations = [env.reset(1)]
    writer.add_observation(observations[0])
    actions = []
    for t in range(steps):
        action = np.full(7, 0.1 * t, np.float32)
        step = env.step(action, render=rendered(t))
        writer.add_step(action, step.reward, step.success, "expert", "expert")
        writer.add_observation(step.observation)
        observations.append(step.observation)
        actions.append(action)
    if image_steps is not None:
        writer._image_steps = image_steps
    writer.finish(_meta(steps))
    return observations, np.stack(actions)


def test_round_trip(tmp_path):
    observations, actions = _write_episode(tmp_path / "e.mcap")
    episode = read_episode(tmp_path / "e.mcap")
    assert episode.meta == _meta(4)
    assert episode.images["global"].shape == (5, 8, 8, 3) and episode.images["global"].dtype == np.uint8
    np.testing.assert_array_equal(episode.images["wrist"][2], observations[2].wrist)
    np.testing.assert_allclose(episode.proprio[3, :3], observations[3].eef_pos, rtol=1e-6)
    np.testing.assert_allclose(episode.actions, actions)
    assert episode.action_source == ["expert"] * 4 and episode.success.tolist() == [False, False, False, True]  # fake: success from step 3 + 1 % 4
    assert read_episode_meta(tmp_path / "e.mcap") == _meta(4)


def test_an_episode_with_every_image_has_no_images_record(tmp_path):
    _write_episode(tmp_path / "e.mcap")
    with open(tmp_path / "e.mcap", "rb") as handle:
        assert [m.name for m in make_reader(handle).iter_metadata()] == ["episode"]
    assert read_episode(tmp_path / "e.mcap").image_steps.tolist() == [0, 1, 2, 3, 4]


def test_observations_without_images_keep_everything_else(tmp_path):
    full, actions = _write_episode(tmp_path / "full.mcap", steps=5)
    _write_episode(tmp_path / "some.mcap", steps=5, rendered=lambda t: t % 2 == 1)  # observations 2, 4
    episode, every = read_episode(tmp_path / "some.mcap"), read_episode(tmp_path / "full.mcap")
    assert episode.image_steps.tolist() == [0, 2, 4] and episode.images["global"].shape == (3, 8, 8, 3)
    np.testing.assert_array_equal(episode.images["wrist"][1], full[2].wrist)
    np.testing.assert_array_equal(episode.proprio, every.proprio)
    np.testing.assert_array_equal(episode.actions, actions)


def test_an_episode_without_any_image_reads_as_empty_views(tmp_path):
    observation = FakeEnvSpec().build("Lift").reset(1)
    writer = EpisodeWriter(tmp_path / "e.mcap")
    writer.add_observation(dataclasses.replace(observation, agentview=None, wrist=None))
    writer.finish(_meta(0))
    episode = read_episode(tmp_path / "e.mcap")
    assert episode.image_steps.tolist() == [] and episode.images["wrist"].shape == (0, 8, 8, 3)


def test_images_record_that_disagrees_with_the_camera_messages_is_refused(tmp_path):
    _write_episode(tmp_path / "e.mcap", steps=3, rendered=lambda t: t == 0, image_steps=[0, 2])
    with pytest.raises(CorruptEpisodeError, match=r"e\.mcap: /camera/global holds other observations"):
        read_episode(tmp_path / "e.mcap")
    _write_episode(tmp_path / "f.mcap", steps=3, rendered=lambda t: t == 0, image_steps=[1, 0])
    with pytest.raises(CorruptEpisodeError, match=r"f\.mcap: bad images metadata"):
        read_episode(tmp_path / "f.mcap")


def test_an_observation_with_one_view_only_is_refused(tmp_path):
    observation = FakeEnvSpec().build("Lift").reset(0)
    writer = EpisodeWriter(tmp_path / "e.mcap")
    with pytest.raises(ValueError, match="observation 0: one camera view"):
        writer.add_observation(dataclasses.replace(observation, wrist=None))
    writer.abort()


def test_foxglove_image_schema_and_channels(tmp_path):
    _write_episode(tmp_path / "e.mcap")
    with open(tmp_path / "e.mcap", "rb") as handle:
        summary = make_reader(handle).get_summary()
    by_topic = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    assert by_topic["/camera/global"].name == "foxglove.RawImage"
    assert by_topic["/camera/wrist"].encoding == "protobuf"
    assert {"/proprio", "/action", "/reward", "/objects"} <= set(by_topic)


def test_same_input_gives_same_bytes(tmp_path):
    _write_episode(tmp_path / "a.mcap")
    _write_episode(tmp_path / "b.mcap")
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage"])
def test_damaged_file_is_refused_naming_it(tmp_path, damage):
    path = tmp_path / "e.mcap"
    _write_episode(path, steps=30)
    data = bytearray(path.read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "flip":
        data[len(data) // 3] ^= 0xFF
    else:
        data = bytearray(b"not an mcap file at all")
    path.write_bytes(bytes(data))
    with pytest.raises(CorruptEpisodeError, match=r"e\.mcap"):
        read_episode(path)


def test_killed_writer_leaves_no_episode(tmp_path):
    writer = EpisodeWriter(tmp_path / "e.mcap")
    writer.add_observation(FakeEnvSpec().build("Lift").reset(0))
    assert not (tmp_path / "e.mcap").exists()  # only the hidden temp file exists until finish()
    writer.abort()
    assert list(tmp_path.iterdir()) == []
