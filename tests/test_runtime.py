"""Devices and precision: they reach the config hash and the lineage, the CPU fp32 path keeps the
bytes of the project before devices existed, bf16 runs, and a CUDA run where a GPU is present."""

import hashlib
import json

import numpy as np
import pytest
import torch

from pave_core.artifacts import ArtifactWriter, open_artifact, sha256_file
from pave_core.config import ActorParams, Params, RuntimeParams, config_hash
from pave_core.features import ENCODER_FILE, FEATURES_FILE, load_features
from pave_core.models.critic import CriticConfig
from pave_core.policy import load_policy
from pave_core.runtime import DeviceError, Runtime, device_type, resolve_device
from pave_core.train.actor import TrainingPart, build_training_set, train_actor
from pave_core.train.critic import train_critic
import stages.actor
from tests.fakes import FakeEnvSpec
from tests.test_features import encoded  # noqa: F401  (fixture)
from tests.test_train_actor import fixture_config

# sha256 of what main (ec7a8ad, before devices existed) wrote for the same inputs and seeds, on AVX2
# (tests/conftest.py caps the CPU kernels there)
MAIN_FEATURES = "7cf5f960d78ca0cd3497d9dd0d127dd66d8ca2e1e6201ccdc8035bafee62ed2d"
MAIN_ACTOR = "6ecc4117fa0e497930dc1951536ff37842120f7878216d89e3a163a5bc996040"
MAIN_ACT = "1d81953b3bdf4922ed7ed209e36fead6f574db61fb5f6ffe30934a60223e0b72"
MAIN_CRITIC = "2c9773dc94b2ec92b39168cb7ad9450c7e29794981351bf0ead8f62f62ff3ca2"
NO_CUDA = "no CUDA device here (torch %s): the CUDA path runs where a GPU is present" % torch.__version__


def _train(features_dir, out, runtime=Runtime.of("cpu")):
    config = fixture_config()
    data = build_training_set([TrainingPart(load_features(open_artifact(features_dir)), lambda row: "positive")],
                              config.horizon_fractions, config.chunk_size)
    out.mkdir()
    return train_actor(config, features_dir / ENCODER_FILE, data, out, steps=4, batch_size=4, lr=1e-3,
                       weight_decay=0.0, warmup_steps=1, label_dropout=0.3, seed=0, log_every=1, runtime=runtime)


@pytest.fixture(scope="module")
def features_dir(encoded, tmp_path_factory):  # noqa: F811
    dest = tmp_path_factory.mktemp("runtime") / "features"
    with ArtifactWriter(dest, kind="features", stage="t", round=0, config_hash="c") as tmp:
        for f in encoded[3].iterdir():
            (tmp / f.name).write_bytes(f.read_bytes())
    return dest


def _critic_digest(runtime: Runtime) -> str:
    g = torch.Generator().manual_seed(0)
    states, proprio = torch.randn(40, 5, 16, generator=g).half(), torch.randn(40, 9, generator=g)
    y = -torch.rand(40, generator=g).double().numpy()
    critic, _ = train_critic(CriticConfig(), states, proprio, y, steps=5, batch_size=8, lr=1e-3, seed=0,
                             runtime=runtime)
    digest = hashlib.sha256()
    for _, value in sorted(critic.state_dict().items()):
        digest.update(value.cpu().numpy().tobytes())
    return digest.hexdigest()


def test_cpu_fp32_keeps_the_bytes_of_main(features_dir, tmp_path):
    assert sha256_file(features_dir / FEATURES_FILE) == MAIN_FEATURES
    _train(features_dir, tmp_path / "actor")
    assert sha256_file(tmp_path / "actor/model.safetensors") == MAIN_ACTOR
    chunk = load_policy(tmp_path / "actor", device="cpu").act(FakeEnvSpec(image_size=64).build("Lift").reset(3),
                                                               "lift the red cube")
    assert hashlib.sha256(chunk.tobytes()).hexdigest() == MAIN_ACT
    assert _critic_digest(Runtime.of("cpu")) == MAIN_CRITIC


def test_device_and_precision_enter_the_config_hash():
    def chash(**runtime):
        return config_hash(Params(runtime=RuntimeParams(**runtime)), stages.actor.READS)

    assert chash(device="cpu") != chash(device="cpu", precision="bf16")
    assert chash(device="cuda") != chash(device="cpu")
    assert chash(device="cuda:1") == chash(device="cuda")  # which card of a kind: the same bytes
    assert chash(device="auto") == chash(device=device_type("auto"))
    with pytest.raises(ValueError, match="device"):
        RuntimeParams(device="gpu")


def test_the_lineage_records_device_precision_and_processes(features_dir, tmp_path):
    params = Params(actor=ActorParams(steps=2, batch_size=4, curriculum_tasks=[], curriculum_steps=0, warmup_steps=1),
                    runtime=RuntimeParams(device="cpu", precision="bf16"))
    demos = open_artifact(features_dir)
    stages.actor.train_into(tmp_path / "actor", 0, params, "c", fixture_config(),
                            [TrainingPart(load_features(demos), lambda row: "positive")], [demos])
    meta = json.loads((tmp_path / "actor/ARTIFACT.json").read_text())
    assert meta["runtime"] == {"device": "cpu", "device_name": "cpu", "precision": "bf16", "processes": 1}


def test_bf16_autocast_trains_and_acts_on_the_cpu(features_dir, tmp_path):
    log = _train(features_dir, tmp_path / "actor", Runtime.of("cpu", "bf16"))
    assert all(np.isfinite(row["loss"]) for row in log)
    assert sha256_file(tmp_path / "actor/model.safetensors") != MAIN_ACTOR
    chunk = load_policy(tmp_path / "actor", precision="bf16").act(FakeEnvSpec(image_size=64).build("Lift").reset(3),
                                                                   "lift the red cube")
    assert chunk.shape == (20, 7) and chunk.dtype == np.float32 and np.all(np.isfinite(chunk))


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is present")
def test_a_cuda_device_on_a_machine_without_one_is_one_clear_error():
    assert device_type("auto") == "cpu" and resolve_device("auto") == torch.device("cpu")
    with pytest.raises(DeviceError, match=r"^runtime.device=cuda:0: torch .* sees no CUDA device on this machine"):
        resolve_device("cuda:0")


@pytest.mark.skipif(not torch.cuda.is_available(), reason=NO_CUDA)
def test_cuda_trains_and_acts_with_the_cpu_draws(features_dir, tmp_path):
    log = _train(features_dir, tmp_path / "cuda", Runtime.of("cuda"))
    cpu = _train(features_dir, tmp_path / "cpu")
    # the same batches and noise: the first loss (before any update) agrees to float precision
    assert log[0]["loss"] == pytest.approx(cpu[0]["loss"], rel=1e-3)
    chunk = load_policy(tmp_path / "cuda", device="cuda").act(FakeEnvSpec(image_size=64).build("Lift").reset(3),
                                                               "lift the red cube")
    assert chunk.shape == (20, 7) and np.all(np.isfinite(chunk))
