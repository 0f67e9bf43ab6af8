"""Shared by the probing benchmarks: scripted expert frames with privileged object positions, and a
ridge probe scored on held-out episodes."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from pave_core.episodes.splits import init_state_ids
from pave_core.sim.families import make_env, make_expert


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


def cached_expert_frames(task: str, episodes: int, image_size: int, cache_dir: Path, split: str = "dev") -> ExpertFrames:
    """``expert_frames``, kept in ``cache_dir`` as .npz: the scripted episodes are deterministic, so
    benchmarks that probe several encoders on the same frames collect them once."""
    path = Path(cache_dir) / f"frames-{split}-{task}-{episodes}ep-{image_size}px.npz"
    if path.is_file():
        with np.load(path) as stored:
            return ExpertFrames(**{name: stored[name] for name in stored.files})
    frames = expert_frames(task, episodes, image_size, split)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **asdict(frames))
    return frames


def _ridge_predictions(x: np.ndarray, y: np.ndarray, train: np.ndarray, evaluate: np.ndarray,
                       alphas: tuple[float, ...]) -> dict[float, np.ndarray]:
    """Ridge predictions on ``evaluate`` for each alpha, features standardised on ``train``; solved
    in the dual (kernel) form when there are more features than training rows (unpooled token
    grids: 12k-50k features), where it is the same estimator at a fraction of the cost."""
    mean, std = x[train].mean(0), x[train].std(0) + 1e-6
    a, b = (x[train] - mean) / std, (x[evaluate] - mean) / std
    y_mean = y[train].mean(0)
    if a.shape[1] <= a.shape[0]:
        gram, cross = a.T @ a, a.T @ (y[train] - y_mean)
        return {alpha: b @ np.linalg.solve(gram + alpha * np.eye(len(gram)), cross) + y_mean for alpha in alphas}
    values, vectors = np.linalg.eigh(a @ a.T)
    projected = vectors.T @ (y[train] - y_mean)
    kernel = b @ a.T @ vectors
    return {alpha: kernel @ (projected / (values + alpha)[:, None]) + y_mean for alpha in alphas}


def ridge_probe(x: np.ndarray, y: np.ndarray, episode: np.ndarray) -> dict:
    """R^2 per target column on the last quarter of the episodes (never fitted or used to choose);
    the ridge strength is chosen on the 15% of episodes before them."""
    x = x.astype(np.float64)
    episodes = int(episode.max()) + 1
    test = episode >= int(0.75 * episodes)
    val = ~test & (episode >= int(0.6 * episodes))
    fit = ~test & ~val
    alphas = (1.0, 10.0, 100.0, 1000.0, 10000.0)

    def r2(evaluate: np.ndarray, prediction: np.ndarray) -> np.ndarray:
        return 1 - ((y[evaluate] - prediction) ** 2).sum(0) / ((y[evaluate] - y[evaluate].mean(0)) ** 2).sum(0)

    on_val = _ridge_predictions(x, y, fit, val, alphas)
    alpha = max(alphas, key=lambda a: r2(val, on_val[a]).mean())
    scores = r2(test, _ridge_predictions(x, y, ~test, test, (alpha,))[alpha])
    return {"alpha": alpha, "r2": [round(float(v), 4) for v in scores], "r2_mean": round(float(scores.mean()), 4),
            "feature_dim": int(x.shape[1]), "held_out_episodes": int(episodes - int(0.75 * episodes))}


def probe_by_data_size(x: np.ndarray, y: np.ndarray, episode: np.ndarray, sizes: tuple[int, ...]) -> dict:
    """R^2 per target column on the last quarter of the episodes when the probe is fitted on only
    the first ``size`` episodes, the ridge strength chosen on the 15% of episodes before the test:
    how much of a probe's shortfall is the number of distinct scenes it was fitted on."""
    x = x.astype(np.float64)
    episodes = int(episode.max()) + 1
    test = episode >= int(0.75 * episodes)
    val = ~test & (episode >= int(0.6 * episodes))
    alphas = (1.0, 10.0, 100.0, 1000.0, 10000.0)

    def r2(evaluate: np.ndarray, prediction: np.ndarray) -> np.ndarray:
        return 1 - ((y[evaluate] - prediction) ** 2).sum(0) / ((y[evaluate] - y[evaluate].mean(0)) ** 2).sum(0)

    results = {}
    for size in sizes:
        fit = episode < min(size, int(0.6 * episodes))
        on_val = _ridge_predictions(x, y, fit, val, alphas)
        alpha = max(alphas, key=lambda a: r2(val, on_val[a]).mean())
        results[str(int(min(size, int(0.6 * episodes))))] = [
            round(float(v), 4) for v in r2(test, _ridge_predictions(x, y, fit, test, (alpha,))[alpha])]
    return results
