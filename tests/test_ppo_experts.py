"""Per-task PPO experts: warm start, PPO, the gate, safetensors round trip, resume, committed manifests."""

import json
import shutil

import numpy as np
import pytest

import datasets_build.expert_store as store
import datasets_build.ppo_experts as ppo
from datasets_build.benchmarks import get_demonstrators
from datasets_build.expert_store import PPOExpert, PPOSettings
from datasets_build.ppo_experts import evaluate_expert, train_expert
from lerobot_dcrl import atomic
from tests.cli import lock_held_elsewhere

TINY = PPOSettings(
    update_timesteps=1024, batch_size=256, n_envs=1, bc_episodes=10, bc_epochs=300, value_epochs=100,
    ppo_frames=1024, gate_episodes=10, selection_episodes=2, selection_every=1024,
)  # fmt: skip


def _random_actor(seed=0):
    rng = np.random.default_rng(seed)
    return lambda observation: rng.uniform(-1, 1, size=4).astype(np.float32)


@pytest.fixture(scope="module")
def reach_expert(tmp_path_factory):
    root = tmp_path_factory.mktemp("experts")
    return root, train_expert("metaworld", "reach-v3", TINY, root)


def test_a_tiny_budget_expert_beats_a_random_policy(reach_expert):
    root, manifest = reach_expert
    assert manifest["phase"] == "done" and manifest["frames"]["ppo"] == TINY.ppo_frames
    assert manifest["frames"]["bc"] > 0 and manifest["algorithm"].startswith("PPO")
    expert = PPOExpert("metaworld", "reach-v3", root)
    expert_success, expert_return = evaluate_expert(expert.act, "metaworld", "reach-v3", episodes=10, seed=7)
    random_success, random_return = evaluate_expert(
        _random_actor(), "metaworld", "reach-v3", episodes=10, seed=7
    )
    assert expert_return > random_return + 1.0 and expert_success > random_success


def test_saved_expert_reloads_to_the_same_actions(reach_expert, tmp_path):
    root, _ = reach_expert
    policy = store.load_expert_policy(store.expert_dir("metaworld", "reach-v3", root))
    store.save_expert(
        policy,
        tmp_path / "copy",
        json.loads((store.expert_dir("metaworld", "reach-v3", root) / "manifest.json").read_text()),
    )
    reloaded = store.load_expert_policy(tmp_path / "copy")
    observations = np.random.default_rng(0).normal(size=(16, 39)).astype(np.float32)
    np.testing.assert_array_equal(
        policy.predict(observations, deterministic=True)[0],
        reloaded.predict(observations, deterministic=True)[0],
    )
    assert not any(p.suffix in (".pkl", ".zip", ".pt") for p in (tmp_path / "copy").iterdir())  # no pickle


def test_the_gate_rejects_a_random_policy():
    success, _ = evaluate_expert(_random_actor(), "metaworld", "reach-v3", episodes=10)
    assert success < ppo.gate_success(get_demonstrators("metaworld"))


@pytest.mark.slow
def test_finished_experts_are_skipped_and_killed_runs_resume(reach_expert, tmp_path, monkeypatch):
    root, manifest = reach_expert
    monkeypatch.setattr(ppo, "make_ppo", lambda *a, **k: pytest.fail("a finished expert was trained again"))
    assert train_expert("metaworld", "reach-v3", TINY, root) == manifest
    monkeypatch.undo()

    evaluate_for_real = ppo.evaluate_expert

    def killed_at_the_gate(act, benchmark, task, episodes, seed=ppo.GATE_SEED, phase="gate"):
        if seed == ppo.GATE_SEED:
            raise KeyboardInterrupt
        return evaluate_for_real(act, benchmark, task, episodes, seed, phase)

    monkeypatch.setattr(ppo, "evaluate_expert", killed_at_the_gate)  # killed after PPO, during the gate
    with pytest.raises(KeyboardInterrupt):
        train_expert("metaworld", "push-v3", TINY, tmp_path)
    saved = json.loads((store.staging_dir("metaworld", "push-v3", tmp_path) / "manifest.json").read_text())
    assert saved["phase"] == "ppo" and saved["frames"]["ppo"] == TINY.ppo_frames
    assert not store.expert_dir("metaworld", "push-v3", tmp_path).exists()  # nothing half-trained in place
    monkeypatch.undo()
    monkeypatch.setattr(ppo, "expert_demonstrations", lambda *a: pytest.fail("the warm start was redone"))
    resumed = train_expert("metaworld", "push-v3", TINY, tmp_path)
    assert resumed["phase"] == "done" and "gate_success_rate" in resumed
    assert (
        json.loads((store.expert_dir("metaworld", "push-v3", tmp_path) / "manifest.json").read_text())
        == resumed
    )
    assert not store.staging_dir("metaworld", "push-v3", tmp_path).exists()


def test_a_killed_runs_trash_beside_an_expert_is_removed_by_the_next_run(reach_expert, tmp_path):
    """What a kill leaves (a marked trash directory beside the expert, a marked partial copy beside its staging
    directory, beside a retry's attempt) is removed by the next trainer or retry, even one with nothing to do."""
    root, manifest = reach_expert
    shutil.copytree(root, tmp_path, dirs_exist_ok=True)
    final = store.expert_dir("metaworld", "reach-v3", tmp_path)
    attempt = store.expert_dir("metaworld", "reach-v3", tmp_path / store.STAGING_DIR / "retries")
    beside = [final, store.staging_dir("metaworld", "reach-v3", tmp_path), attempt]
    trash = [
        atomic._marked_directory(path, kind)
        for path, kind in zip(beside, ["old", "incomplete", "old"], strict=True)
    ]
    assert train_expert("metaworld", "reach-v3", TINY, tmp_path) == manifest  # finished: nothing trained
    assert [path.exists() for path in trash] == [False, False, True]  # the trainer's own, not the retry's
    assert ppo.retry_expert("metaworld", "reach-v3", TINY, tmp_path) == manifest  # accepted: left as it is
    assert not trash[2].exists() and (final / "manifest.json").is_file()


def test_other_settings_on_an_existing_expert_are_refused(reach_expert):
    root, _ = reach_expert
    with pytest.raises(ValueError, match="other settings"):
        train_expert("metaworld", "reach-v3", PPOSettings(), root)


@pytest.mark.slow
def test_a_second_trainer_of_the_same_expert_refuses_at_once(tmp_path):
    with (
        lock_held_elsewhere(ppo.expert_lock_file("metaworld", "reach-v3", tmp_path)),
        pytest.raises(RuntimeError, match=r"metaworld expert of 'reach-v3' .* is in use by another running"),
    ):
        train_expert("metaworld", "reach-v3", TINY, tmp_path)
    assert not store.expert_dir("metaworld", "reach-v3", tmp_path).exists()


def test_missing_expert_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no PPO expert for maze task 'MAP07'"):
        PPOExpert("maze", "MAP07", tmp_path)


def test_an_expert_of_another_input_encoding_is_refused(reach_expert, tmp_path):
    root, manifest = reach_expert
    shutil.copytree(store.expert_dir("metaworld", "reach-v3", root), tmp_path / "old")
    (tmp_path / "old" / "manifest.json").write_text(json.dumps({**manifest, "input": "an_old_encoding"}))
    with pytest.raises(ValueError, match="'an_old_encoding', not the current 'state'; retrain it"):
        store.load_expert_policy(tmp_path / "old")


def test_every_committed_expert_passes_the_gate_or_is_listed_as_failed():
    failures = (store.EXPERTS_DIR / "FAILURES.md").read_text()
    manifests = sorted(store.EXPERTS_DIR.glob("*/*/manifest.json"))
    assert manifests, "no committed expert"
    for path in manifests:
        manifest = json.loads(path.read_text())
        gate = ppo.gate_success(get_demonstrators(manifest["benchmark"]))
        assert manifest["phase"] == "done", path
        assert manifest["gate_success_rate"] >= gate or f"`{manifest['task']}`" in failures, path


def test_the_exporter_records_demonstrations_of_a_committed_ppo_expert(tmp_path):
    from datasets_build.export import ExportSettings, export_dataset

    root = export_dataset(
        ["reach-v3"], tmp_path / "ppo_demos", ExportSettings(episodes=2, expert="ppo"), workers=1
    )
    record = json.loads((root / "meta" / "dcrl_provenance.json").read_text())["tasks"]["reach-v3"]
    assert record["expert"] == "ppo" and record["kept"] == 2


def test_a_larger_budget_continues_a_rejected_expert(reach_expert, tmp_path):
    root, manifest = reach_expert
    shutil.copytree(root, tmp_path, dirs_exist_ok=True)
    path = tmp_path / "metaworld" / "reach-v3" / "manifest.json"
    rejected = {**manifest, "accepted": False, "gate_success_rate": 0.5}
    path.write_text(json.dumps(rejected))
    more = PPOSettings(**{**TINY.__dict__, "ppo_frames": 2 * TINY.ppo_frames})
    assert train_expert("metaworld", "reach-v3", TINY, tmp_path) == rejected  # same budget: left as it is
    continued = train_expert("metaworld", "reach-v3", more, tmp_path)
    assert continued["frames"]["ppo"] == 2 * TINY.ppo_frames and continued["phase"] == "done"
    assert continued["frames"]["bc"] == manifest["frames"]["bc"]  # the warm start was not redone
    assert (
        json.loads(path.read_text()) == continued
        and not (tmp_path / store.STAGING_DIR / "metaworld" / "reach-v3").exists()
    )


def test_the_maze_expert_input_gives_the_planners_waypoints_in_the_agent_frame():
    from datasets_build.expert_inputs import MAZE_EXPERT_INPUT_DIM, maze_waypoint_input
    from datasets_build.maze_planner import shortest_cell_path
    from lerobot_dcrl.envs.maze.generator import cell_of, mazes

    maze = mazes()["MAP01"]
    start, goal = np.array([100.0, 100.0]), np.array([700.0, 700.0])  # cells (0, 0) and (3, 3)
    path = shortest_cell_path(maze, cell_of(start), cell_of(goal))
    first = (np.array(path[1][::-1]) + 0.5) * 200  # the next cell's centre, (x, y) = (col, row)
    facing = np.degrees(np.arctan2(*(first - start)[::-1]))
    x = maze_waypoint_input("MAP01")(np.array([*start, 0.0, 0.0, *goal, facing], dtype=np.float32))
    assert x.shape == (MAZE_EXPERT_INPUT_DIM,)
    ahead, left = x[:2]
    assert ahead == pytest.approx(1.0, abs=1e-5) and left == pytest.approx(0.0, abs=1e-5)  # 200 units ahead
    assert x[-1] == pytest.approx(len(path) / 16)
    with pytest.raises(ValueError, match="a maze state has 7 values"):
        maze_waypoint_input("MAP01")(np.zeros(39))


def test_the_committed_maze_expert_demonstrates_through_its_input_encoding(tmp_path):
    from datasets_build.export import ExportSettings, export_dataset

    settings = ExportSettings(episodes=3, benchmark="maze", expert="ppo")
    root = export_dataset(["MAP01"], tmp_path / "maze_ppo", settings, "local/dcrl_maze", workers=1)
    record = json.loads((root / "meta" / "dcrl_provenance.json").read_text())["tasks"]["MAP01"]
    assert record["expert"] == "ppo" and record["kept"] == 3 and record["attempted"] <= 4


def test_model_selection_restores_the_best_weights_seen(tmp_path):
    import torch

    model = ppo.make_ppo("metaworld", "reach-v3", TINY, n_envs=1)
    states, actions, _ = ppo.expert_demonstrations("metaworld", "reach-v3", TINY)
    ppo.behaviour_clone(model.policy, states, actions, TINY)
    good = {k: v.clone() for k, v in model.policy.state_dict().items()}
    manifest: dict = {}
    selection = ppo.ModelSelection(model, "metaworld", "reach-v3", TINY, manifest, tmp_path)
    selection.evaluate(0)
    with torch.no_grad():
        for parameter in model.policy.action_net.parameters():
            parameter.zero_()  # a policy that never moves: worse
    selection.evaluate(1024)
    assert manifest["selection"]["best"][0] == 0 and len(manifest["selection"]["evaluations"]) == 2
    selection.restore_best()
    for key, value in model.policy.state_dict().items():
        torch.testing.assert_close(value, good[key])
    selection.discard()
    assert not (tmp_path / ppo.BEST_WEIGHTS_FILE).exists()
    model.get_env().close()


def test_a_finished_expert_records_its_model_selection(reach_expert):
    _, manifest = reach_expert
    evaluations = manifest["selection"]["evaluations"]
    assert [frames for frames, *_ in evaluations] == [0, TINY.ppo_frames]
    assert manifest["selection"]["best"] in evaluations


def test_the_committed_expert_table_matches_the_manifests():
    from datasets_build.expert_table import TABLE_FILE, expert_table

    assert (store.EXPERTS_DIR / TABLE_FILE).read_text() == expert_table(), (
        "experts/README.md is stale: run python -m datasets_build.expert_table"
    )


@pytest.mark.slow
@pytest.mark.parametrize("committed_success", [-1.0, 2.0])  # below and above any attempt's figure
def test_a_retry_keeps_the_better_of_two_attempts(reach_expert, tmp_path, committed_success):
    root, manifest = reach_expert
    shutil.copytree(root, tmp_path, dirs_exist_ok=True)
    final = store.expert_dir("metaworld", "reach-v3", tmp_path)
    rejected = {**manifest, "accepted": False, "gate_success_rate": committed_success}
    (final / "manifest.json").write_text(json.dumps(rejected))
    lower_lr = PPOSettings(**{**TINY.__dict__, "learning_rate": 1e-4})
    kept = ppo.retry_expert("metaworld", "reach-v3", lower_lr, tmp_path)
    assert json.loads((final / "manifest.json").read_text()) == kept
    (other,) = kept["attempts"]
    assert {kept["settings"]["learning_rate"], other["settings"]["learning_rate"]} == {
        1e-4,
        TINY.learning_rate,
    }
    assert (kept["settings"]["learning_rate"] == 1e-4) == (committed_success < 0)
    assert kept["gate_success_rate"] >= other["gate_success_rate"]
    assert committed_success in (kept["gate_success_rate"], other["gate_success_rate"])
    assert not (tmp_path / store.STAGING_DIR / "retries" / "metaworld" / "reach-v3").exists()
    assert ppo.retry_expert("metaworld", "reach-v3", lower_lr, tmp_path) == kept  # tried: left as it is


@pytest.mark.parametrize(
    ("benchmark", "task", "return_tolerance"), [("metaworld", "reach-v3", 1.0), ("maze", "MAP51", None)]
)
def test_a_committed_experts_gate_figure_is_re_measured(benchmark, task, return_tolerance):
    """Two committed experts (a Meta-World one and a maze one) passed their gate at 100% over the gate's seeds
    200000.. (their manifests): their first 10 gate episodes, measured again here with the real simulator on the
    same seeds with the same deterministic actor, all succeed (the gate's episodes, re-run), and reach-v3's mean
    return is the manifest's within the spread of a 10-episode mean."""
    from datasets_build.expert_store import (
        EXPERTS_DIR,
        MANIFEST_FILE,
        deterministic_actor,
        expert_dir,
        load_expert_policy,
    )

    directory = expert_dir(benchmark, task, EXPERTS_DIR)
    manifest = json.loads((directory / MANIFEST_FILE).read_text())
    assert manifest["gate_success_rate"] == 1.0 and manifest["gate_episodes"] == 100
    act = deterministic_actor(load_expert_policy(directory))  # as the gate measured it, on its training env
    success, mean_return = evaluate_expert(act, benchmark, task, episodes=10, seed=ppo.GATE_SEED)
    assert success == 1.0, f"{success:.0%} of the gate's first 10 episodes, which all succeeded at the gate"
    if return_tolerance is not None:
        assert abs(mean_return - manifest["gate_mean_return"]) < return_tolerance, (mean_return, manifest)
