"""The online path only: ``load_policy(actor_dir).act(observation, instruction) -> (20, 7)``.

Loads the frozen encoder, projector, LoRA backbone, placeholders and flow action expert, and
nothing else: the local and multi-horizon predictors are neither built nor read from the
checkpoint, and no paired-future encoder or critic exists here. The condition is fixed (positive
by default, sec. 3.3) and the chunk is sampled with the configured Euler steps (4), the backbone
running once per chunk; the flow-time conditioning of those steps is computed once at load. With a
guidance weight w other than 1 (and 0), every chunk also reads the null condition, both in one batch,
and the sampler mixes their velocities (classifier-free guidance); w = 0 is the null condition.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors import safe_open

from pave_core.config import ActionNoiseHold, ActionNoiseScale
from pave_core.models.action_expert import euler_time_conditions
from pave_core.models.actor import CONFIG_FILE, WEIGHTS_FILE, WorldActionActor, parameter_counts
from pave_core.models.config import ActorConfig
from pave_core.models.tokenizer import Condition, load_tokenizer, tokenize_prompts
from pave_core.normalizer import NORMALIZER_FILE, Normalizer
from pave_core.runtime import CPU, Runtime

_OFFLINE_PREFIXES = ("local_predictor.", "mh_predictor.")


class Policy:
    def __init__(self, actor: WorldActionActor, tokenizer, normalizer: Normalizer,
                 condition: Condition, seed: int, offline_only_parameters: int, runtime: Runtime = CPU,
                 guidance: float = 1.0) -> None:
        self.runtime = runtime
        self.actor, self.tokenizer, self.normalizer = actor.to(runtime.device).eval(), tokenizer, normalizer
        # what the sampler runs: w = 0 is the null condition's velocity alone, and w is void under null
        self.condition: Condition = "null" if guidance == 0.0 else condition
        self.guidance = 1.0 if self.condition == "null" else guidance
        # a CPU generator on every device: the same seed gives the same noise on a GPU
        self.generator = torch.Generator().manual_seed(seed)
        with torch.no_grad():  # fixed weights and Euler grid: computed once, not once per chunk
            self._time_conditions = euler_time_conditions(actor.action_expert, actor.config.num_flow_steps)
        self._prompts: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}
        counts = parameter_counts(actor)
        self.online_parameters = counts["online"]
        self.offline_only_parameters = offline_only_parameters

    def _prompt(self, instruction: str) -> tuple[torch.Tensor, torch.Tensor]:
        """The prompt of the condition, and with guidance the null one after it (2 rows)."""
        if instruction not in self._prompts:
            conditions = [self.condition] if self.guidance == 1.0 else [self.condition, "null"]
            self._prompts[instruction] = tuple(t.to(self.runtime.device) for t in tokenize_prompts(
                self.tokenizer, [instruction] * len(conditions), conditions))
        return self._prompts[instruction]

    @torch.inference_mode()  # ~7% faster than no_grad at batch 1; outputs leave as numpy
    def act(self, observation, instruction: str) -> np.ndarray:
        """A (H, 7) chunk of de-normalised actions in [-1, 1] from the current observation."""
        n = self.normalizer
        proprio = (np.asarray(observation.proprio, np.float32) - n.proprio_mean) / n.proprio_std
        config = self.actor.config
        noise = torch.randn((1, config.chunk_size, config.action_dim), generator=self.generator)
        device = self.runtime.device
        with self.runtime.autocast():
            chunk = self.actor.act(torch.from_numpy(np.ascontiguousarray(observation.agentview))[None].to(device),
                                   torch.from_numpy(np.ascontiguousarray(observation.wrist))[None].to(device),
                                   torch.from_numpy(proprio)[None].to(device), *self._prompt(instruction),
                                   noise=noise.to(device), time_conditions=self._time_conditions,
                                   guidance=self.guidance)
        return np.clip(chunk[0].float().cpu().numpy() * n.action_std + n.action_mean, -1.0, 1.0)


def load_policy(actor_dir: Path | str, condition: Condition = "positive", seed: int = 0, device: str = "cpu",
                precision: str = "fp32", guidance: float = 1.0) -> Policy:
    """The deployable actor of ``actor_dir`` with a fixed condition; ``seed`` seeds flow noise.
    ``device`` (auto, cpu, cuda, cuda:N) and ``precision`` (fp32, bf16) are runtime.device and
    runtime.precision's values; ``guidance`` is the classifier-free guidance weight w (1: none)."""
    actor_dir = Path(actor_dir)
    saved = ActorConfig.model_validate_json((actor_dir / CONFIG_FILE).read_text())
    # weights 0 = branches not built: the deployed module has no predictor at all
    actor = WorldActionActor(saved.model_copy(update={"lambda_local": 0.0, "lambda_mh": 0.0}),
                             load_pretrained=False)
    state, offline = {}, 0
    with safe_open(str(actor_dir / WEIGHTS_FILE), framework="pt") as weights:
        for key in weights.keys():
            if key.startswith(_OFFLINE_PREFIXES):
                offline += int(np.prod(weights.get_slice(key).get_shape()))
            else:
                state[key] = weights.get_tensor(key)
    actor.load_state_dict(state, strict=True)
    return Policy(actor, load_tokenizer(actor_dir), Normalizer.load(actor_dir / NORMALIZER_FILE),
                  condition, seed, offline, Runtime.of(device, precision), guidance)


@dataclass(frozen=True)
class PolicySpec:
    """A picklable controller recipe for collection workers: a policy executing the first
    ``execute_steps`` actions of each chunk before sampling the next one."""

    actor_dir: str
    policy_version: str
    execute_steps: int = 8
    condition: Condition = "positive"
    seed: int = 0
    device: str = "cpu"  # runtime.device and runtime.precision, resolved in each worker
    precision: str = "fp32"
    action_noise: float = 0.0  # exploration (collect_rollouts.action_noise); evaluation acts without
    action_noise_scale: ActionNoiseScale = "spread"
    action_noise_hold: ActionNoiseHold = "step"
    guidance: float = 1.0  # classifier-free guidance weight w (evaluate.guidance, collect_rollouts.guidance)
    action_source = "policy"

    def build(self, task: str) -> "PolicyController":
        # the checkpoint file's identity in the key: an actor retrained at the same path is reloaded
        stat = os.stat(Path(self.actor_dir) / WEIGHTS_FILE)
        policy = _shared_policy(self.actor_dir, (stat.st_ino, stat.st_mtime_ns, stat.st_size), self.condition,
                                self.device, self.precision, self.guidance)
        return PolicyController(policy, self.execute_steps, self.policy_version, self.seed, self.action_noise,
                                self.action_noise_scale, self.action_noise_hold)


@functools.lru_cache(maxsize=1)
def _shared_policy(actor_dir: str, weights_identity: tuple[int, int, int], condition: Condition, device: str,
                   precision: str, guidance: float) -> Policy:
    """One loaded policy per worker process for every task it rolls out (1.4-2.5 s a load here):
    the controllers share it one at a time, and each episode reseeds its generator."""
    return load_policy(actor_dir, condition, device=device, precision=precision, guidance=guidance)


class PolicyController:
    action_source = "policy"

    def __init__(self, policy: Policy, execute_steps: int, policy_version: str, seed: int,
                 action_noise: float = 0.0, action_noise_scale: ActionNoiseScale = "spread",
                 action_noise_hold: ActionNoiseHold = "step") -> None:
        self.policy, self.seed, self.instruction = policy, seed, ""
        self.execute_steps, self.policy_version, self.action_noise = execute_steps, policy_version, action_noise
        # per dimension: "spread" follows the training data's std, so the next actor's z-scored targets
        # get noise of std action_noise on every dimension, not ~100 std on one the demos hold still
        self._noise_std = action_noise * (policy.normalizer.action_std if action_noise_scale == "spread" else 1.0)
        self.action_noise_hold = action_noise_hold
        self._queue: list[np.ndarray] = []
        self._noise = np.random.default_rng(0)
        self._held_noise: np.ndarray | None = None

    def reset(self, observation, episode_seed: int, instruction: str) -> None:
        self._queue, self.instruction = [], instruction
        self.policy.generator.manual_seed(self.seed * 1_000_003 + episode_seed)
        self._noise = np.random.default_rng([self.seed, episode_seed])  # apart from the flow noise's stream

    def act(self, observation) -> np.ndarray:
        new_chunk = not self._queue
        if new_chunk:
            self._queue = list(self.policy.act(observation, self.instruction)[: self.execute_steps])
        action = self._queue.pop(0)
        if not self.action_noise:
            return action
        if new_chunk or self.action_noise_hold == "step":
            self._held_noise = (self._noise.standard_normal(action.shape) * self._noise_std).astype(action.dtype)
        return action + self._held_noise  # what is executed, and so recorded and trained on, is the perturbed action

    def reads_images_next(self) -> bool:
        return not self._queue  # the next act samples a new chunk from its observation
