"""GIFs of episodes play in real time, whichever observations kept their images."""

import numpy as np
from PIL import Image

from pave_core.episodes.mcap_episode import EpisodeMeta, EpisodeWriter
from pave_core.media import write_episode_gif
from tests.fakes import FakeEnvSpec


def _episode(path, steps, rendered):
    env = FakeEnvSpec().build("Lift")
    writer = EpisodeWriter(path)
    writer.add_observation(env.reset(1))
    for t in range(steps):
        action = np.zeros(7, np.float32)
        step = env.step(action, render=rendered(t))
        writer.add_step(action, step.reward, False, "policy", "p")
        writer.add_observation(step.observation)
    writer.finish(EpisodeMeta(
        episode_id="r1-Lift-3000001", task="Lift", instruction="lift the red cube", init_state_id=3000001,
        split="heldout", round=1, policy_version="p", action_source="policy", outcome="failure",
        length=steps, config_hash="c" * 64, image_size=8))


def _durations(path):
    with Image.open(path) as gif:
        durations = []
        for frame in range(gif.n_frames):
            gif.seek(frame)
            durations.append(gif.info["duration"])
        return gif.size, durations


def test_every_observation_is_a_frame_of_a_twentieth_of_a_second(tmp_path):
    _episode(tmp_path / "e.mcap", steps=4, rendered=lambda t: True)
    write_episode_gif(tmp_path / "e.mcap", tmp_path / "e.gif")
    assert _durations(tmp_path / "e.gif") == ((32, 16), [50] * 5)  # both 8-px views side by side, x2


def test_a_frame_stays_up_until_the_next_observation_with_images(tmp_path):
    # a policy replanning every 3 steps: images at observations 0, 3, 6 of 0..7
    _episode(tmp_path / "e.mcap", steps=7, rendered=lambda t: (t + 1) % 3 == 0)
    write_episode_gif(tmp_path / "e.mcap", tmp_path / "e.gif")
    assert _durations(tmp_path / "e.gif") == ((32, 16), [150, 150, 100])
