"""Shared by the probing benchmarks: scripted expert frames with privileged object positions, and a
ridge probe scored on held-out episodes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pave_core.episodes.splits import init_state_ids
from pave_core.sim.env import make_env
from pave_core.sim.experts import make_expert


@dataclass
class ExpertFrames:
    """Every observation of ``episodes`` scripted episodes, stacked (N frames)."""

    agentview: np.ndarray  # (N, H, W, 3) uint8
    wrist: np.ndarray  # (N, H, W, 3) uint8
    proprio: np.ndarray  # (N, 9) float32, raw
    object_pos: np.ndarray  # (N, 3) the task's main object [m]
    eef_pos: np.ndarray  # (N, 3) [m]
    episode: np.ndarray  # (N,) episode index
    step: np.ndarray  # (N,) time index within the episode


def expert_frames(task: str, episodes: int, image_size: int, split: str = "dev") -> ExpertFrames:
    env, expert = make_env(task, image_size=image_size), make_expert(task)
    observations, episode_of, step_of = [], [], []
    for episode, state in enumerate(init_state_ids(split, episodes)):
        observation = env.reset(state)
        expert.reset(observation)
        frames = [observation]
        for _ in range(env.horizon):
            result = env.step(expert.act(observation))
            observation = result.observation
            frames.append(observation)
            if result.success:
                break
        observations += frames
        episode_of += [episode] * len(frames)
        step_of += list(range(len(frames)))
    env.close()
    stack = lambda f: np.stack([f(o) for o in observations])  # noqa: E731
    return ExpertFrames(stack(lambda o: o.agentview), stack(lambda o: o.wrist), stack(lambda o: o.proprio),
                        stack(lambda o: o.object_pos[:3]), stack(lambda o: o.eef_pos), np.array(episode_of),
                        np.array(step_of))


def ridge_probe(x: np.ndarray, y: np.ndarray, episode: np.ndarray) -> dict:
    """R^2 per target column on the last quarter of the episodes (never fitted or used to choose);
    the ridge strength is chosen on the 15% of episodes before them."""
    episodes = int(episode.max()) + 1
    test = episode >= int(0.75 * episodes)
    val = ~test & (episode >= int(0.6 * episodes))
    fit = ~test & ~val

    def r2(train: np.ndarray, evaluate: np.ndarray, alpha: float) -> np.ndarray:
        mean, std = x[train].mean(0), x[train].std(0) + 1e-6
        a, y_mean = (x[train] - mean) / std, y[train].mean(0)
        w = np.linalg.solve(a.T @ a + alpha * np.eye(a.shape[1]), a.T @ (y[train] - y_mean))
        prediction = (x[evaluate] - mean) / std @ w + y_mean
        return 1 - ((y[evaluate] - prediction) ** 2).sum(0) / ((y[evaluate] - y[evaluate].mean(0)) ** 2).sum(0)

    alpha = max((1.0, 10.0, 100.0, 1000.0, 10000.0), key=lambda a: r2(fit, val, a).mean())
    scores = r2(~test, test, alpha)
    return {"alpha": alpha, "r2": [round(float(v), 4) for v in scores], "r2_mean": round(float(scores.mean()), 4),
            "feature_dim": int(x.shape[1]), "held_out_episodes": int(episodes - int(0.75 * episodes))}
