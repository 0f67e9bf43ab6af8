import numpy as np
import pytest

from pave_core.episodes.splits import init_state_ids
from pave_core.sim.behaviour import expert_episode
from pave_core.sim.experts import finger_axis_angle
from pave_core.sim.families import make_env, make_expert
from pave_core.sim.tasks import STRATEGIES, get_task

pytestmark = pytest.mark.sim

# A few init states per task (the full measurement is benchmarks/bench_collect.py
# --experts). Cameras are off: the physics is the same (test_env.py checks it).
CASES = {"Lift": [0, 1, 2], "Stack": [0, 7, 13], "PickPlaceCan": [5, 8]}


def run_episode(task, init_id, env):
    expert = make_expert(task)
    obs = env.reset(init_id)
    expert.reset(obs)
    actions = []
    for _ in range(get_task(task).horizon):
        a = expert.act(obs)
        actions.append(a)
        res = env.step(a)
        obs = res.observation
        if res.success:
            return True, np.array(actions)
    return False, np.array(actions)


@pytest.mark.parametrize("task", list(CASES))
def test_expert_succeeds(task):
    with make_env(task, render=False) as env:
        for init_id in CASES[task]:
            ok, actions = run_episode(task, init_id, env)
            assert ok, f"{task} expert failed on init_state_id={init_id}"
            assert actions.shape[1] == 7 and actions.dtype == np.float32
            assert np.all(np.abs(actions) <= 1.0)
            assert set(np.unique(actions[:, 6])) <= {-1.0, 1.0}
            if task != "Stack":
                assert np.all(actions[:, 3:6] == 0.0)  # position-only


# Each strategy on the first demo states, to the horizon (benchmarks/bench_strategies.py measures
# more): successes and the successful episodes' mean length. Direct and detour always succeed, the
# detour about 1.3-2x as long; hasty fails on about half. The physics is deterministic, so the counts
# are exact; the lengths get a step's slack.
STRATEGY_RATES = {
    "Lift": (20, {"direct": (20, 34.65), "detour": (20, 68.8), "hasty": (11, 38.09)}),
    "Stack": (10, {"direct": (10, 74.4), "detour": (10, 108.2), "hasty": (4, 67.75)}),
    "PickPlaceCan": (8, {"direct": (8, 157.62), "detour": (8, 197.62), "hasty": (3, 127.67)}),
}


@pytest.mark.parametrize("task", list(STRATEGY_RATES))
def test_strategies_rates_lengths_and_what_the_classifier_names_them(task):
    states, expected = STRATEGY_RATES[task]
    with make_env(task, render=False) as env:
        for strategy in STRATEGIES:
            episodes = [expert_episode(env, make_expert(task, strategy), state, get_task(task).horizon)
                        for state in init_state_ids("demo", states)]
            successes, mean_length = expected[strategy]
            won = [e.length for e in episodes if e.success]
            assert len(won) == successes, f"{task} {strategy}: {len(won)}/{states} succeeded"
            assert np.mean(won) == pytest.approx(mean_length, abs=1.0), f"{task} {strategy}"
            assert [e.behaviour for e in episodes] == [strategy] * states, f"{task} {strategy}: misnamed"


def test_expert_deterministic():
    with make_env("Lift", render=False) as env:
        _, a = run_episode("Lift", 3, env)
        _, b = run_episode("Lift", 3, env)
    np.testing.assert_array_equal(a, b)


def test_expert_requires_reset():
    from pave_core.sim.env import Observation

    z = np.zeros(3)
    obs = Observation(np.zeros((2, 2, 3), np.uint8), np.zeros((2, 2, 3), np.uint8), z, np.array([1.0, 0, 0, 0]), np.zeros(2), z)
    with pytest.raises(RuntimeError):
        make_expert("Lift").act(obs)


def test_finger_axis_angle():
    # Identity orientation: the fingers lie on the world y axis.
    assert np.isclose(finger_axis_angle(np.array([0.0, 0.0, 0.0, 1.0])), np.pi / 2)
    # Panda start pose (180 deg about x): still along y (as a line).
    ang = finger_axis_angle(np.array([1.0, 0.0, 0.0, 0.0]))
    assert np.isclose(abs(ang), np.pi / 2)


class _Frozen:
    """A policy that never moves: the rollout stalls from its first step."""

    action_source, policy_version = "policy", "frozen"

    def reset(self, observation, episode_seed, instruction):
        pass

    def act(self, observation):
        return np.zeros(7, dtype=np.float32)

    def reads_images_next(self):
        return False


def test_a_stalled_lift_rollout_is_finished_by_the_expert(lift_env, tmp_path):
    """Simulated corrections on the real simulator: the shaped-reward progress of a frozen policy
    stays flat, the expert takes over after correct_after steps, and finishes the task."""
    from pave_core.collect import CollectSettings, EpisodeJob, _ExpertController, run_episode
    from pave_core.episodes.mcap_episode import read_episode
    from tests.fakes import FakeEnvSpec

    lift_env.reset(1_000_000)
    start = lift_env.progress()
    assert 0.0 <= start < 0.5
    settings = CollectSettings(env=FakeEnvSpec(image_size=64), horizons={"Lift": 90}, config_hash="c" * 64,
                               correct_after=10)
    meta = run_episode(lift_env, _Frozen(), EpisodeJob("Lift", 1_000_000, "evolution", 1), settings,
                       tmp_path / "e.mcap", corrector=_ExpertController("Lift", "expert", "correction"))
    sources = read_episode(tmp_path / "e.mcap").action_source
    assert sources[:10] == ["policy"] * 10 and set(sources[10:]) == {"correction"}
    assert meta.outcome == "success" and lift_env.progress() == pytest.approx(1.0)
