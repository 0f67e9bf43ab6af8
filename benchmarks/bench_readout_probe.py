"""Where a trained actor keeps, or loses, the object's position: linear probes along the online path,
and how much its actions move when only the visual tokens change.

Why: the 3-task base actor places the gripper along x about 4x worse than the same model trained
on Lift alone (bench_heldout_fit.py) although the frozen tokens locate the cube (bench_actor.py's
probe). This asks, on scripted Lift expert frames of the ``dev`` split that no actor saw:

- ``probe``: ridge R^2 of the cube position and of the cube-minus-gripper offset (x, y, z) from
  (a) the frozen tokens E(o_t), the same for every actor; (b) Qwen's hidden states at the visual
  positions, V_t; (c) its hidden states at the action placeholders, M_t, which alone (with the
  proprio) reach the action expert. Train/test split by episode, as in bench_actor.py.
- ``visual_sensitivity``: the deployed sampler (positive condition, 4 Euler steps, fixed noise) on
  each frame, then again with the frame's visual tokens replaced by those of the frame at the
  same step of another episode (another cube position); mean squared change of the first
  ``--execute`` de-normalised actions, per dimension. ``noise_sensitivity`` is the change from a
  second noise draw alone, the scale to read it against. A blind actor's visual sensitivity is 0.

Usage::

    python benchmarks/bench_readout_probe.py --actor three_task=data/r0/actor --actor lift_only=DIR
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np
import torch

from pave_core.models.action_expert import sample_actions
from pave_core.models.tokenizer import tokenize_prompts
from pave_core.policy import Policy, load_policy
from pave_core.sim.tasks import get_task

from probing import ExpertFrames, expert_frames, ridge_probe
from results_file import write_results


def _swap_partners(frames: ExpertFrames, rng: np.random.Generator) -> np.ndarray:
    """For each frame, a frame of another episode at the same step (or that episode's last)."""
    episodes = int(frames.episode.max()) + 1
    first = np.searchsorted(frames.episode, np.arange(episodes))
    length = np.bincount(frames.episode)
    other = (frames.episode + rng.integers(1, episodes, len(frames.episode))) % episodes
    return first[other] + np.minimum(frames.step, length[other] - 1)


def _probes(x: np.ndarray, frames: ExpertFrames) -> dict:
    """Held-out R^2 (x, y, z) of the cube position and of the cube-minus-gripper offset from ``x``."""
    targets = {"object": frames.object_pos, "object_minus_eef": frames.object_pos - frames.eef_pos}
    return {target: ridge_probe(x, y, frames.episode)["r2"] for target, y in targets.items()}


@torch.no_grad()
def readout(policy: Policy, frames: ExpertFrames, instruction: str, tokens: torch.Tensor, partner: np.ndarray,
            execute: int, seed: int) -> dict:
    actor, n = policy.actor, policy.normalizer
    visual_input = actor._visual_input(tokens)
    proprio = torch.from_numpy((frames.proprio - n.proprio_mean) / n.proprio_std).float()
    std, mean = torch.from_numpy(n.action_std).float(), torch.from_numpy(n.action_mean).float()
    generator = torch.Generator().manual_seed(seed)
    hidden = {"visual_hidden": [], "placeholders": []}
    change = {"visual": torch.zeros(actor.config.action_dim), "noise": torch.zeros(actor.config.action_dim)}
    count = len(partner)
    for start in range(0, count, 256):
        idx = torch.arange(start, min(start + 256, count))
        ids, mask = tokenize_prompts(policy.tokenizer, [instruction] * len(idx), ["positive"] * len(idx))
        visual, placeholders = actor.backbone(visual_input[idx], ids, mask)
        _, swapped = actor.backbone(visual_input[torch.from_numpy(partner[idx.numpy()])], ids, mask)
        hidden["visual_hidden"].append(visual.flatten(1))
        hidden["placeholders"].append(placeholders.flatten(1))
        shape = (len(idx), actor.config.chunk_size, actor.config.action_dim)
        noise, other_noise = torch.randn(shape, generator=generator), torch.randn(shape, generator=generator)

        def executed(states: torch.Tensor, draw: torch.Tensor) -> torch.Tensor:
            chunk = sample_actions(actor.action_expert, states, proprio[idx], actor.config.num_flow_steps, draw)
            return (chunk * std + mean).clamp(-1, 1)[:, :execute]

        base = executed(placeholders, noise)
        change["visual"] += (executed(swapped, noise) - base).pow(2).mean(1).sum(0)
        change["noise"] += (executed(placeholders, other_noise) - base).pow(2).mean(1).sum(0)
    return {"probe": {name: _probes(torch.cat(states).numpy(), frames) for name, states in hidden.items()},
            "visual_sensitivity": [round(float(v), 5) for v in change["visual"] / count],
            "noise_sensitivity": [round(float(v), 5) for v in change["noise"] / count]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--actor", action="append", required=True, metavar="NAME=DIR",
                        help="an actor artifact directory, named; repeat to compare")
    parser.add_argument("--task", default="Lift")
    parser.add_argument("--episodes", type=int, default=40, help="dev episodes (a quarter held out by the probe)")
    parser.add_argument("--execute", type=int, default=8, help="actions executed per chunk (evaluate.execute_steps)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/readout_probe.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    actors = {name: load_policy(directory) for name, directory in (a.split("=", 1) for a in args.actor)}
    first = next(iter(actors.values())).actor
    encoder_state = first.encoder.state_dict()
    for name, policy in actors.items():  # the frozen-token probe and the swaps assume one encoder
        if any(not torch.equal(v, encoder_state[k]) for k, v in policy.actor.encoder.state_dict().items()):
            raise SystemExit(f"actor {name} has another frozen encoder than the first actor")
    frames = expert_frames(args.task, args.episodes, first.config.encoder.crop_size)
    with torch.no_grad():
        tokens = first.encoder.encode_current(torch.from_numpy(frames.agentview), torch.from_numpy(frames.wrist))
    partner = _swap_partners(frames, np.random.default_rng(args.seed))
    frozen = _probes(tokens.flatten(1).numpy(), frames)
    results = {"task": args.task, "split": "dev", "episodes": args.episodes, "frames": len(partner),
               "execute": args.execute, "frozen_tokens_probe": frozen, "actors": {}}
    print("frozen tokens", json.dumps(frozen), flush=True)
    instruction = get_task(args.task).instruction
    for name, policy in actors.items():
        results["actors"][name] = readout(policy, frames, instruction, tokens, partner, args.execute, args.seed)
        print(name, json.dumps(results["actors"][name]), flush=True)
    write_results(args.out, results)


if __name__ == "__main__":
    main()
