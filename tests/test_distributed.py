"""Data-parallel training on 2 gloo processes against one process, and a rank killed mid-stage."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

from pave_core.artifacts import ArtifactWriter, open_artifact
from pave_core.config import ActorParams, ModelParams, Params
from pave_core.distributed import World, current_world, launch, process_group
from pave_core.features import ENCODER_FILE, load_features
from pave_core.models.config import VJEPA2EncoderConfig
from pave_core.models.critic import CriticConfig
from pave_core.train.actor import TrainingPart, build_training_set, train_actor
from pave_core.train.critic import train_critic
from tests.test_features import encoded  # noqa: F401  (fixture)
from tests.test_train_actor import fixture_config

ROOT = Path(__file__).resolve().parents[1]
STEPS, BATCH = 30, 8


def _train(features_dir: str, out_dir: str) -> None:
    """One rank (or the one process) of the comparison: its actor's log and weights and its critic's
    under out_dir/rank<r> (one launch for both: starting ranks costs most of the time)."""
    torch.set_num_threads(1)
    world = current_world()
    config = fixture_config()
    data = build_training_set([TrainingPart(load_features(open_artifact(features_dir)), lambda row: "positive")],
                              config.horizon_fractions, config.chunk_size)
    out = Path(out_dir) / f"rank{world.rank}"
    out.mkdir(parents=True)
    with process_group(world, torch.device("cpu")):
        log = train_actor(config, Path(features_dir) / ENCODER_FILE, data, out, steps=STEPS, batch_size=BATCH,
                          lr=1e-3, weight_decay=0.0, warmup_steps=2, label_dropout=0.3, seed=0, log_every=1,
                          world=world)
        _train_critic(out, world)
    (out / "log.json").write_text(json.dumps(log))


@pytest.fixture(scope="module")
def features_dir(encoded, tmp_path_factory):  # noqa: F811
    root = tmp_path_factory.mktemp("ddp") / "data" / "r0"
    with ArtifactWriter(root / "features", kind="features", stage="encode", round=0, config_hash="c",
                        extra={"encoder": VJEPA2EncoderConfig().model_dump(), "local_offset": 2,
                               "fractions": [0.5, 1.0]}) as tmp:
        for f in encoded[3].iterdir():
            (tmp / f.name).write_bytes(f.read_bytes())
    return root / "features"


def test_world_shards_split_a_batch_in_order():
    assert [World(r, 2).shard(8) for r in (0, 1)] == [slice(0, 4), slice(4, 8)]
    with pytest.raises(ValueError, match="does not split"):
        World(0, 3).shard(8)


def _train_critic(out: Path, world: World) -> None:
    g = torch.Generator().manual_seed(0)
    states, proprio = torch.randn(64, 5, 16, generator=g).half(), torch.randn(64, 9, generator=g)
    y = -torch.rand(64, generator=g).double().numpy()
    critic, log = train_critic(CriticConfig(width=32), states, proprio, y, steps=20, batch_size=8, lr=1e-3, seed=0,
                               world=world)
    torch.save({"log": log, "weights": torch.cat([p.detach().flatten() for p in critic.parameters()])},
               out / "critic.pt")


def test_two_gloo_ranks_train_actor_and_critic_like_one_process_with_the_same_weights(features_dir, tmp_path):
    _train(str(features_dir), str(tmp_path / "one"))
    launch(2, _train, (str(features_dir), str(tmp_path / "two")))
    one = json.loads((tmp_path / "one/rank0/log.json").read_text())
    ranks = [json.loads((tmp_path / f"two/rank{r}/log.json").read_text()) for r in (0, 1)]
    assert ranks[0] == ranks[1]  # logged losses are all-reduced over the ranks
    deviation = max(abs(a["loss"] - b["loss"]) / a["loss"] for a, b in zip(one, ranks[0]))
    print(f"largest relative loss deviation over {STEPS} updates: {deviation:.2e}")
    assert deviation < 0.02
    weights = [(tmp_path / f"two/rank{r}/model.safetensors").read_bytes() for r in (0, 1)]
    assert weights[0] == weights[1]  # DDP keeps every rank's weights identical

    # the critic, trained in the same ranks
    alone, *critics = (torch.load(tmp_path / f"{run}/critic.pt") for run in ("one/rank0", "two/rank0", "two/rank1"))
    assert torch.equal(critics[0]["weights"], critics[1]["weights"])
    assert [row["loss"] for row in critics[0]["log"]] == pytest.approx([row["loss"] for row in alone["log"]], rel=1e-3)
    # Adam turns float noise in near-zero gradients into steps of up to lr: weights agree to a few lr
    torch.testing.assert_close(critics[0]["weights"], alone["weights"], rtol=0, atol=5e-3)


def _rank_pids(parent: int) -> list[int]:
    """The ranks torchrun's launcher in ``parent`` spawned, in rank order (it starts them in order;
    their RANK is set after the spawn, so their /proc environ does not show it)."""
    pids = []
    for entry in Path("/proc").iterdir():
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            command = (entry / "cmdline").read_bytes()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == parent and b"spawn_main" in command:
            pids.append(int(entry.name))
    return sorted(pids)


def test_a_killed_rank_fails_the_stage_in_one_line_naming_it_and_nothing_is_written(features_dir):
    work = features_dir.parents[2]
    params = Params(model=ModelParams(), actor=ActorParams(steps=100_000, batch_size=4, processes=2,
                                                           curriculum_tasks=[], curriculum_steps=0, warmup_steps=1))
    (work / "params.yaml").write_text(yaml.safe_dump(params.model_dump(mode="json")))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    stage = subprocess.Popen([sys.executable, "-c", "from stages.cli import app; app()", "actor", "--round", "0"],
                             cwd=work, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
    try:
        deadline = time.time() + 300
        while len(ranks := _rank_pids(stage.pid)) < 2 and time.time() < deadline:
            time.sleep(0.2)
        assert len(ranks) == 2, "the ranks never started"
        time.sleep(5)  # into training: the ranks have joined their process group
        os.kill(ranks[1], signal.SIGKILL)
        _, stderr = stage.communicate(timeout=300)
    finally:  # a failed check must not leave the stage and its ranks training
        if stage.poll() is None:
            os.killpg(stage.pid, signal.SIGKILL)
    errors = [line for line in stderr.splitlines() if line.startswith("error:")]
    assert stage.returncode == 2 and errors == [
        "error: data/r0/actor: rank 1 of 2 failed (killed by SIGKILL); nothing was written"], stderr[-2000:]
    assert not (work / "data/r0/actor").exists() and not list((work / "data/r0").glob(".actor.tmp-*"))

