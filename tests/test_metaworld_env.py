"""The dcrl_metaworld env on real Meta-World v3 / MuJoCo."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from datasets_build.experts import make_expert
from lerobot_dcrl.envs.metaworld_env import DcrlMetaworldEnv


@pytest.fixture
def reach_env():
    env = DcrlMetaworldEnv("reach-v3", render_frames=False)
    yield env
    env.close()


def test_passes_gymnasium_env_checker(reach_env):
    check_env(reach_env, skip_render_check=True)


def test_seeded_reset_reproduces_the_initial_state(reach_env):
    first, _ = reach_env.reset(seed=7)
    other, _ = reach_env.reset(seed=8)
    again, _ = reach_env.reset(seed=7)
    np.testing.assert_array_equal(first["agent_pos"], again["agent_pos"])
    assert not np.allclose(first["agent_pos"][36:39], other["agent_pos"][36:39])  # the goal moved


def _run_expert(env, seed):
    expert = make_expert("scripted", env.task)
    obs, info = env.reset(seed=seed)
    originals, rewards = [info["original_reward"]], []
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(expert.act(obs["agent_pos"]))
        rewards.append(reward)
        originals.append(info["original_reward"])
    return rewards, originals, terminated, truncated, info


def test_modified_reward_telescopes_to_last_minus_first_original_reward(reach_env):
    rewards, originals, *_ = _run_expert(reach_env, seed=3)
    np.testing.assert_allclose(rewards, np.diff(originals), atol=1e-9)
    assert sum(rewards) == pytest.approx(originals[-1] - originals[0], abs=1e-6)
    assert sum(rewards) != pytest.approx(sum(originals[1:]))  # not the original reward


def test_success_terminates(reach_env):
    rewards, _, terminated, truncated, info = _run_expert(reach_env, seed=3)
    assert terminated and not truncated
    assert info["is_success"] is True
    assert len(rewards) < 500


def test_time_limit_truncates_and_is_success_on_every_step():
    env = DcrlMetaworldEnv("push-v3", max_episode_steps=5, render_frames=False)
    env.reset(seed=0)
    flags = []
    for _ in range(5):
        _, _, terminated, truncated, info = env.step(np.zeros(4, np.float32))
        flags.append((terminated, truncated))
        assert info["is_success"] is False
    assert flags == [(False, False)] * 4 + [(False, True)]
    env.close()


def test_render_returns_an_rgb_frame():
    env = DcrlMetaworldEnv("reach-v3", render_size=64)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 64, 3) and frame.dtype == np.uint8
    assert frame.std() > 0  # a real picture when OSMesa is installed (scripts/setup.sh installs it)
    env.close()


@pytest.mark.parametrize(
    ("action", "message"),
    [(np.zeros(3, np.float32), "shape"), (np.array([0, np.nan, 0, 0], np.float32), "NaN")],
)
def test_bad_actions_are_rejected(reach_env, action, message):
    reach_env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        reach_env.step(action)


def test_unknown_task_is_rejected():
    with pytest.raises(ValueError, match="unknown Meta-World task 'reach-v2'"):
        DcrlMetaworldEnv("reach-v2")


def test_render_degrades_to_blank_frames_when_gl_fails(caplog):
    env = DcrlMetaworldEnv("reach-v3", render_size=32)
    env.reset(seed=0)

    def broken_gl():
        raise RuntimeError("cannot create an OpenGL context")

    env._env.render = broken_gl  # what a machine without a working GL driver does
    with caplog.at_level("WARNING"):
        frame = env.render()
    assert frame.shape == (32, 32, 3) and not frame.any()
    assert "rendering failed" in caplog.text and "cannot create an OpenGL context" in caplog.text
    assert not env.render().any()
    env.close()


def test_no_gl_library_means_blank_frames_and_a_warning(monkeypatch, caplog):
    monkeypatch.setenv("MUJOCO_GL", "no-such-backend")
    with caplog.at_level("WARNING"):
        env = DcrlMetaworldEnv("reach-v3", render_size=16)
    assert "renders blank frames" in caplog.text
    env.reset(seed=0)
    assert env.render().shape == (16, 16, 3) and not env.render().any()
    env.close()


def test_the_same_seed_seeds_each_task_differently():
    """Meta-World's object and goal draws come from a seed mixed with the task, so seed s is not the same
    relative place of every task's ranges; the same (task, seed) is the same episode."""
    from lerobot_dcrl.envs.seeding import task_rng, task_seed

    seeds = {task: [task_seed(s, task) for s in range(50)] for task in ("reach-v3", "push-v3")}
    assert not set(seeds["reach-v3"]) & set(seeds["push-v3"])
    assert seeds["reach-v3"] == [task_seed(s, "reach-v3") for s in range(50)]
    assert (
        task_rng(3, "reach-v3").random()
        == task_rng(3, "reach-v3").random()
        != task_rng(3, "push-v3").random()
    )
