"""LIBERO task family: the registry against LIBERO's own, the env contract for one task, the
isolation mapping (heldout ids -> LIBERO's fixed init states, other splits sampled), in one env build
(about 10 s) shared by the tests."""

import re
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("libero", reason="LIBERO not installed (the 'libero' extra)")

from pave_core.episodes.splits import SPLIT_BLOCK, init_state_ids, split_of  # noqa: E402
from pave_core.sim.families import make_env  # noqa: E402
from pave_core.sim.tasks import LIBERO_HORIZONS, TASKS, get_task  # noqa: E402
from tests.observations import FIELDS, assert_same, rollout  # noqa: E402

pytestmark = pytest.mark.sim

ROOT = Path(__file__).resolve().parents[2]
TASK = "libero_object.0"
SUITES = ("libero_spatial", "libero_object", "libero_goal", "libero_10", "libero_90")
HELDOUT = init_state_ids("heldout", 1)[0]  # heldout offset 0 -> LIBERO's fixed state 0


@pytest.fixture(scope="module")
def env():
    with make_env(TASK, image_size=64) as e:
        yield e


# ---------------------------------------------------------------------- registry
def test_registry_matches_liberos_own():
    from pave_core.sim.libero import libero_benchmark

    for suite in SUITES:
        bench = libero_benchmark(suite)
        specs = [s for s in TASKS.values() if s.suite == suite]
        assert len(specs) == bench.n_tasks == (90 if suite == "libero_90" else 10)
        for i, spec in enumerate(specs):
            task = bench.get_task(i)
            assert spec.name == f"{suite}.{i}" and spec.index == i and spec.family == "libero"
            assert (spec.env_name, spec.instruction) == (task.name, task.language)
            assert spec.horizon == LIBERO_HORIZONS[suite]
    assert get_task("libero_object.0").instruction == "pick up the alphabet soup and place it in the basket"
    assert [LIBERO_HORIZONS[s] for s in SUITES[:4]] == [220, 280, 300, 520]


def test_generated_table_is_up_to_date():
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import libero_table
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    assert libero_table.render() == libero_table.TABLE.read_text(), "re-run scripts/libero_table.py"


def test_task_names_are_file_and_key_safe():
    for name, spec in TASKS.items():
        assert re.fullmatch(r"[A-Za-z0-9_.]+", name), name
        assert spec.family in ("robosuite", "libero")
    assert {s.family for s in TASKS.values() if s.name in ("Lift", "Stack", "PickPlaceCan")} == {"robosuite"}


def test_registry_import_is_light():
    import subprocess

    code = (
        "import sys; import pave_core.sim.tasks as t; assert 'libero_object.9' in t.TASKS; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('libero', 'robosuite', 'mujoco', 'torch')))"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


# ---------------------------------------------------------------------- env contract
def test_observation_contract(env):
    assert env.horizon == 280 and env.instruction == get_task(TASK).instruction
    o = env.reset(init_state_ids("demo", 1)[0])
    for img in (o.agentview, o.wrist):
        assert img.shape == (64, 64, 3) and img.dtype == np.uint8 and img.std() > 5
    assert o.eef_pos.shape == (3,) and o.eef_quat.shape == (4,) and o.gripper_qpos.shape == (2,)
    assert np.isclose(np.linalg.norm(o.eef_quat), 1.0)
    assert abs(o.eef_quat[0]) > 0.9 and abs(o.eef_quat[3]) < 0.2  # xyzw: the hand points down
    assert o.proprio.shape == (9,) and o.proprio.dtype == np.float32
    # objects of interest: the alphabet soup, then the basket (bddl order), root-body positions
    assert env.raw.obj_of_interest == ["alphabet_soup_1", "basket_1"]
    assert o.object_pos.shape == (6,) and o.object_pos.dtype == np.float64
    ids = env.object_body_ids()
    np.testing.assert_array_equal(o.object_pos, env.raw.sim.data.body_xpos[ids].reshape(-1))
    # agentview is upright: the floor (and the objects on it) fill the bottom rows, the robot's base
    # and the dark background the top
    grey = o.agentview.astype(float).mean(axis=-1)
    assert grey[-12:].mean() > grey[:6].mean()


def test_steps_success_and_settle(env):
    o = env.reset(init_state_ids("evolution", 1)[0])
    assert env.steps == 0  # the 10 settle steps are not counted
    assert o.gripper_qpos[0] > 0.035  # settled with the gripper open
    res = env.step(np.array([0, 0, 1.0, 0, 0, 0, -1.0]))
    assert env.steps == 1 and res.success is False and res.reward == 0.0 and isinstance(res.reward, float)
    assert res.observation.eef_pos[2] > o.eef_pos[2] + 0.005  # +z moves the hand up (world frame)
    assert env.success() is False and env.progress() == 0.0
    blind = env.step(np.zeros(7), render=False).observation
    assert blind.agentview is None and blind.wrist is None


def test_osc_pose_matches_the_robosuite_tasks(env, lift_env):
    ours = lift_env.raw.robots[0].part_controllers["right"]
    theirs = env.raw.robots[0].part_controllers["right"]
    assert type(ours) is type(theirs) and type(ours).__name__ == "OperationalSpaceController"
    for attr in ("input_max", "input_min", "output_max", "output_min", "kp", "kd"):
        np.testing.assert_array_equal(getattr(ours, attr), getattr(theirs, attr), err_msg=attr)
    for attr in ("input_type", "input_ref_frame", "uncoupling", "use_ori", "impedance_mode", "control_freq"):
        assert getattr(ours, attr) == getattr(theirs, attr), attr
    assert env.raw.control_freq == lift_env.raw.control_freq == 20


def test_reset_is_deterministic_for_a_sampled_and_a_heldout_id(env):
    sampled = init_state_ids("dev", 1, offset=3)[0]
    a = rollout(env, sampled, n_steps=4)
    h = rollout(env, HELDOUT, n_steps=4)
    b = rollout(env, sampled, n_steps=4)
    assert_same(a, b)
    assert_same(h, rollout(env, HELDOUT, n_steps=4))
    state = np.random.get_state()[1].copy()
    env.reset(sampled)
    assert np.array_equal(np.random.get_state()[1], state), "the global NumPy RNG must be left as it was"


def test_a_sampled_placement_does_not_depend_on_the_episode_before():
    # libero_spatial.4 places its bowl in the cabinet's drawer, relative to where the cabinet stands
    with make_env("libero_spatial.4", render=False) as drawer:
        first, other = init_state_ids("dev", 2)
        drawer.reset(first)
        placed = drawer.initial_state.copy()
        drawer.reset(other)
        drawer.reset(first)
        assert np.array_equal(drawer.initial_state, placed)


@pytest.mark.parametrize("task", ["libero_spatial.7", "libero_spatial.4"])  # on the stove, in the drawer
def test_a_sampled_placement_puts_an_object_on_a_fixture_where_the_fixed_states_do(task):
    from pave_core.sim.libero import fixed_init_states

    with make_env(task, render=False) as e:
        bowl = list(e.raw.objects_dict).index("akita_black_bowl_1")
        fixed = _placements(e, fixed_init_states("libero_spatial", int(task.rsplit(".", 1)[1])))[:, bowl]
        sampled = []
        for init_id in init_state_ids("dev", 4):
            e.reset(init_id)
            sampled.append(_placements(e, e.initial_state[None])[0, bowl])
    # the fixture's offset counted twice put .7's bowl 0.4 m beside the stove and 0.9 m up
    assert np.abs(np.mean(sampled, axis=0) - fixed.mean(axis=0)).max() < 0.01


# ---------------------------------------------------------------------- isolation
def _placements(env, states):
    """(n, objects, 3) free-joint positions of the movable objects in flattened MuJoCo states."""
    sim = env.raw.sim
    addrs = [sim.model.get_joint_qpos_addr(o.joints[-1])[0] for o in env.raw.objects_dict.values()]
    return np.stack([states[:, 1 + a : 1 + a + 3] for a in addrs], axis=1)


def test_heldout_ids_are_liberos_fixed_states(env):
    from pave_core.sim.libero import fixed_init_states, fixed_state_index

    fixed = fixed_init_states("libero_object", 0)
    assert fixed.shape[0] == 50
    assert fixed_state_index(HELDOUT + 49) == 49 and fixed_state_index(init_state_ids("demo", 1)[0]) is None
    for k in (0, 7):
        o = env.reset(HELDOUT + k)
        np.testing.assert_array_equal(env.initial_state, fixed[k])  # exactly LIBERO's state k
        # then 10 settle steps: objects drop onto the floor, xy stays within a few mm
        settled = env.raw.sim.get_state().flatten()[None]
        xy = _placements(env, settled)[0, :, :2] - _placements(env, fixed[k : k + 1])[0, :, :2]
        assert np.abs(xy).max() < 0.005
        assert o.object_pos.shape == (6,)


def test_heldout_id_50_is_refused(env):
    with pytest.raises(ValueError, match="50 fixed init states"):
        env.reset(HELDOUT + 50)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(7))  # a refused reset leaves no episode to step
    env.reset(HELDOUT)  # and the env stays usable


def test_sampled_placements_differ_from_every_fixed_state(env):
    from pave_core.sim.libero import fixed_init_states

    fixed = _placements(env, fixed_init_states("libero_object", 0))  # (50, objects, 3)
    ids = [init_state_ids(split, 2)[i] for split in ("demo", "evolution", "dev") for i in range(2)]
    assert len({split_of(i) for i in ids}) == 3 and all(i < 3 * SPLIT_BLOCK for i in ids)
    for init_id in ids:
        env.reset(init_id)
        here = _placements(env, env.initial_state[None])  # the sampled placement, before settling
        # LIBERO's regions are small (one object, the target, sits at the same spot in every
        # placement; the basket varies over 3 cm): the nearest fixed state still has an object >= 1 mm away
        nearest = np.abs(fixed - here).max(axis=(1, 2)).min()
        assert nearest > 0.001, (init_id, nearest)


def test_sampled_placements_start_the_arm_as_noisily_as_liberos_fixed_states(env):
    from pave_core.sim.libero import fixed_init_states

    joints = [1 + j for j in env.raw.robots[0]._ref_joint_pos_indexes]  # flattened state: time, then qpos
    fixed = fixed_init_states("libero_object", 0)[:, joints]  # (50, 7) arm joints
    sampled = []
    for init_id in init_state_ids("dev", 12):
        env.reset(init_id)
        sampled.append(env.initial_state[joints])
    sampled = np.array(sampled)
    # both around the same home pose with about 0.02 rad on every joint (robosuite's default noise)
    assert np.abs(sampled.mean(0) - fixed.mean(0)).max() < 0.02
    assert 0.01 < sampled.std(0).mean() < 0.03 and 0.01 < fixed.std(0).mean() < 0.03


def test_objects_of_interest_with_a_region():
    # libero_goal.2 "put the wine bottle on top of the cabinet": a movable object, then a region site
    with make_env("libero_goal.2", render=False) as goal:
        o = goal.reset(init_state_ids("demo", 1)[0])
        raw = goal.raw
        assert raw.obj_of_interest == ["wine_bottle_1", "wooden_cabinet_1_top_side"]
        site = raw.sim.model.site_name2id("wooden_cabinet_1_top_side")
        expected = np.concatenate([raw.sim.data.body_xpos[raw.obj_body_id["wine_bottle_1"]], raw.sim.data.site_xpos[site]])
        np.testing.assert_array_equal(o.object_pos, expected)
        # only the movable one has a body a layout shift may move
        assert goal.object_body_ids() == [raw.obj_body_id["wine_bottle_1"]]
        assert o.agentview.shape == (64, 64, 3) and not o.agentview.any()  # render=False: blank images


def test_all_seven_robustness_dimensions_and_liberopros_three_apply_to_a_libero_task():
    """Checked by the config before any stage runs; language needs a paraphrase, which a LIBERO task
    has only through its LIBERO-PRO lan variant."""
    import yaml

    from pave_core.config import compose_params_yaml, parse_params
    from pave_core.sim.perturbations import DIMENSIONS
    from pave_core.sim.tasks import LIBERO_PRO_DIMENSIONS, paraphrases_of

    every = sorted(DIMENSIONS) + sorted(LIBERO_PRO_DIMENSIONS)
    params = yaml.safe_load(compose_params_yaml(ROOT / "conf", ["profile=libero", f"robustness.dimensions=[{','.join(every)}]"]))
    assert parse_params(params).robustness.dimensions == every
    assert paraphrases_of(TASK) == (get_task("libero_object_lan.0").instruction,)
    # LIBERO-PRO perturbs four suites, not libero_90: language would be refused there
    assert paraphrases_of("libero_90.0") == ()


def test_robot_init_and_language_perturb_a_fixed_state_and_leave_its_objects_where_they_are(env):
    from pave_core.sim.perturbations import PerturbedEnv

    plain = env.reset(HELDOUT)
    placed = env.initial_state.copy()
    arm = np.array(env.raw.robots[0]._ref_joint_pos_indexes)
    robot_init = PerturbedEnv(env, "robot_init", strength=1.0, seed=0)
    moved = robot_init.reset(HELDOUT)
    # the placed state is LIBERO's fixed state but for the arm's joints (state = time, qpos, qvel)
    assert np.nonzero(env.initial_state != placed)[0].tolist() == (arm + 1).tolist()
    np.testing.assert_array_equal(moved.object_pos, plain.object_pos)  # the objects stay put
    assert np.linalg.norm(moved.eef_pos - plain.eef_pos) > 0.01 and robot_init.instruction == env.instruction
    assert_same([robot_init.reset(HELDOUT)], [moved])  # the same episode draws the same offset
    assert_same([env.reset(HELDOUT)], [plain])  # and a plain reset is LIBERO's state again

    language = PerturbedEnv(env, "language", strength=1.0, seed=0)
    assert_same([language.reset(HELDOUT)], [plain])  # only the instruction changes
    assert language.instruction == get_task("libero_object_lan.0").instruction != env.instruction


def test_a_libero_task_without_a_scripted_expert_is_refused_by_the_config():
    import yaml

    from pave_core.config import ConfigError, compose_params_yaml, parse_params

    params = yaml.safe_load(compose_params_yaml(ROOT / "conf", ["profile=libero"]))
    with pytest.raises(ConfigError, match="'libero_goal.0' has no scripted expert, so no demonstrations"):
        parse_params({**params, "sim": {**params["sim"], "tasks": ["libero_object.0", "libero_goal.0"]}})


def test_the_background_tint_reaches_libero_floor_and_walls():
    from pave_core.sim.perturbations import PerturbedEnvSpec

    images = []
    for strength in (0.0, 1.0):
        perturbed = PerturbedEnvSpec("background", strength, 0, 32).build(TASK)
        images.append(perturbed.reset(HELDOUT).agentview.astype(int))
        perturbed.close()
    assert (np.abs(images[0] - images[1]).sum(-1) > 0).mean() > 0.5  # floor and walls fill most of the view
