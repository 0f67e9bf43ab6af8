"""LIBERO-PRO's variant tasks (libero_object_swap.0 ...): the registry against rpent-liberopro's files,
and one swap and one task variant built, reset to their own fixed init states, stepped and compared
with their original, libero_object.0, and the robustness suite's liberopro_lan dimension (four env builds,
about 20 s)."""

import numpy as np
import pytest

pytest.importorskip("libero", reason="LIBERO not installed (the 'libero' extra)")
pytest.importorskip("liberopro", reason="LIBERO-PRO's files not installed (the 'libero' extra)")

from pave_core.episodes.splits import init_state_ids  # noqa: E402
from pave_core.sim.families import make_env  # noqa: E402
from pave_core.sim.libero import fixed_init_states, libero_bddl_file, liberopro_file  # noqa: E402
from pave_core.sim.tasks import LIBERO_PRO_SUITES, TASKS, UnknownTaskError, get_task  # noqa: E402

pytestmark = pytest.mark.sim

HELDOUT = init_state_ids("heldout", 1)[0]


@pytest.fixture(scope="module")
def envs():
    names = ("libero_object.0", "libero_object_swap.0", "libero_object_task.0")
    built = {name: make_env(name, image_size=64) for name in names}
    yield built
    for env in built.values():
        env.close()


def _xy(env, body: str) -> np.ndarray:
    return env.raw.sim.data.body_xpos[env.raw.obj_body_id[body]][:2].copy()


def _solved_by_dropping(env, obj: str) -> bool:
    """Reset to fixed state 0, put ``obj`` 8 cm above the basket, let it fall: the env's success."""
    env.reset(HELDOUT)
    sim = env.raw.sim
    address = sim.model.get_joint_qpos_addr(env.raw.objects_dict[obj].joints[-1])[0]
    sim.data.qpos[address:address + 3] = sim.data.body_xpos[env.raw.obj_body_id["basket_1"]] + [0, 0, 0.08]
    sim.data.qvel[:] = 0
    sim.forward()
    for _ in range(15):
        env.step(np.array([0.0] * 6 + [-1.0]), render=False)
    return env.success()


# ---------------------------------------------------------------------- registry
def test_variants_are_registered_beside_their_originals():
    variants = [s for s in TASKS.values() if s.original is not None]
    assert len(variants) == 117  # 12 suites x 10, less the 3 malformed bddl files
    for spec in variants:
        original = get_task(spec.original)
        suite, perturbation = LIBERO_PRO_SUITES[spec.suite]
        assert original.suite == suite and original.index == spec.index and spec.family == "libero"
        assert spec.name == f"{spec.suite}.{spec.index}"
        assert (spec.env_name, spec.horizon) == (original.env_name, original.horizon)
        assert libero_bddl_file(spec.suite, spec.index).stem == original.env_name
        # swap keeps the instruction; lan and task change it
        assert (spec.instruction == original.instruction) == (perturbation == "swap"), spec.name
        assert fixed_init_states(spec.suite, spec.index).shape == fixed_init_states(suite, spec.index).shape
    assert get_task("libero_object_lan.0").instruction == "grab alphabet soup and put it into basket"
    assert get_task("libero_object_task.0").instruction == "pick the cream cheese and place it in the basket"


def test_variants_leave_the_word_vocabulary_as_it_was():
    from pave_core.models import ActorConfig
    from pave_core.models.tokenizer import build_word_tokenizer
    from pave_core.train.actor import make_tokenizer

    robosuite = [t.instruction for t in TASKS.values() if t.family == "robosuite"]
    libero = [t.instruction for t in TASKS.values() if t.family == "libero" and t.original is None]
    vocab = make_tokenizer(ActorConfig()).get_vocab()
    assert vocab == build_word_tokenizer(robosuite, 1024, extra=libero).get_vocab()
    assert "grab" not in vocab  # libero_object_lan.0's paraphrase: [UNK], as the suite's own are


def test_malformed_variants_are_not_registered():
    with pytest.raises(UnknownTaskError, match=r"libero_spatial_task\.0 \.\. libero_spatial_task\.9 \(not 3, 7\)"):
        get_task("libero_spatial_task.3")
    with pytest.raises(ValueError, match="unknown LIBERO-PRO suite 'libero_90_swap'"):
        liberopro_file("libero_90_swap", "x", "bddl")
    with pytest.raises(ValueError, match="unknown LIBERO-PRO file kind 'demo'"):
        liberopro_file("libero_object_swap", "x", "demo")
    with pytest.raises(FileNotFoundError, match="libero_object_swap/x.bddl"):
        liberopro_file("libero_object_swap", "x", "bddl")


# ---------------------------------------------------------------------- envs
def test_a_variant_resets_to_its_own_fixed_state_and_steps(envs):
    swap = envs["libero_object_swap.0"]
    fixed = fixed_init_states("libero_object_swap", 0)
    for k in (0, 7):
        o = swap.reset(HELDOUT + k)
        np.testing.assert_array_equal(swap.initial_state, fixed[k])
    assert swap.instruction == "pick up the alphabet soup and place it in the basket"
    assert o.agentview.shape == (64, 64, 3) and o.object_pos.shape == (6,)
    res = swap.step(np.array([0, 0, 1.0, 0, 0, 0, -1.0]))
    assert swap.steps == 1 and res.success is False
    assert res.observation.eef_pos[2] > o.eef_pos[2] + 0.005
    # LIBERO-PRO's fixed states are its own, not LIBERO's
    assert not np.array_equal(fixed, fixed_init_states("libero_object", 0))


def test_swap_exchanges_the_target_and_the_butter(envs):
    original, swap = envs["libero_object.0"], envs["libero_object_swap.0"]
    original.reset(HELDOUT)
    soup, butter = _xy(original, "alphabet_soup_1"), _xy(original, "butter_1")
    swap.reset(HELDOUT)
    assert np.linalg.norm(soup - butter) > 0.15
    assert np.linalg.norm(_xy(swap, "alphabet_soup_1") - butter) < 0.03
    assert np.linalg.norm(_xy(swap, "butter_1") - soup) < 0.03


def test_task_variant_picks_another_object_in_the_same_scene(envs):
    original, task = envs["libero_object.0"], envs["libero_object_task.0"]
    assert original.raw.obj_of_interest == ["alphabet_soup_1", "basket_1"]
    assert task.raw.obj_of_interest == ["cream_cheese_1", "basket_1_contain_region"]
    assert sorted(task.raw.objects_dict) == sorted(original.raw.objects_dict)
    assert task.instruction != original.instruction
    # the goal follows: the cream cheese in the basket solves the variant, the alphabet soup its original
    assert _solved_by_dropping(task, "cream_cheese_1") and not _solved_by_dropping(task, "alphabet_soup_1")
    assert _solved_by_dropping(original, "alphabet_soup_1") and not _solved_by_dropping(original, "cream_cheese_1")


def test_a_liberopro_dimension_evaluates_the_variant_in_its_originals_place():
    from pave_core.sim.perturbations import PerturbedEnvSpec

    env = PerturbedEnvSpec("liberopro_lan", image_size=64).build("libero_object.0")
    try:
        assert env.task == "libero_object_lan.0"
        env.reset(HELDOUT + 1)
        assert env.instruction == "grab alphabet soup and put it into basket"
        np.testing.assert_array_equal(env.initial_state, fixed_init_states("libero_object_lan", 0)[1])
    finally:
        env.close()
    with pytest.raises(ValueError, match="task 'Lift' has no LIBERO-PRO 'swap' variant"):
        PerturbedEnvSpec("liberopro_swap").build("Lift")
