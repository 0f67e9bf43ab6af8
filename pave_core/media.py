"""Rollouts as GIFs: both camera views side by side, in real time, to look at what a
policy did (the metrics say how often it worked, a GIF shows how it failed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from pave_core.episodes.mcap_episode import read_episode
from pave_core.sim.env import CONTROL_FREQ


def write_episode_gif(episode_file: Path, out: Path, scale: int = 2) -> None:
    """Global | wrist view, every observation with images, ``scale`` x upsampled, looping in real time:
    each frame stays up until the next one's step (1/20 s apart when every observation has images)."""
    episode = read_episode(episode_file)
    frames = np.concatenate([episode.images["global"], episode.images["wrist"]], axis=2)
    frames = frames.repeat(scale, axis=1).repeat(scale, axis=2)
    images = [Image.fromarray(frame) for frame in frames]
    shown_for = np.diff(np.append(episode.image_steps, episode.meta.length + 1)) * (1000 // CONTROL_FREQ)
    images[0].save(out, save_all=True, append_images=images[1:], duration=shown_for.tolist(), loop=0,
                   optimize=False)
