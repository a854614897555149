"""The exporter writes one LeRobot v3 dataset that LeRobot loads offline, resumably and crash-safely."""

import json

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

import datasets_build.export as export
from datasets_build.card import expert_cell
from datasets_build.export import DEFAULT_REPO_ID, ExportSettings, export_dataset
from lerobot_dcrl.demos.dataset import PROVENANCE_FILE, DemonstrationBank
from lerobot_dcrl.envs import metaworld_tasks
from tests.cli import lock_held_elsewhere
from tests.conftest import EXPORT_EPISODES, EXPORT_TASKS


def test_dataset_loads_with_features_tasks_and_episodes(exported_root):
    dataset = LeRobotDataset(DEFAULT_REPO_ID, root=exported_root)
    features = dataset.meta.features
    assert features["observation.state"]["shape"] == (39,)
    assert features["action"]["shape"] == (4,)
    for key in ("next.reward", "next.original_reward", "next.success", "next.done"):
        assert key in features
    assert dataset.meta.total_episodes == len(EXPORT_TASKS) * EXPORT_EPISODES
    assert set(dataset.meta.tasks.index) == {metaworld_tasks.task_description(t) for t in EXPORT_TASKS}
    assert not dataset.meta.video_keys
    frame = dataset[0]
    assert frame["task"] == metaworld_tasks.task_description(EXPORT_TASKS[0])
    assert frame["observation.state"].shape == (39,)


def test_episodes_end_at_success_and_rewards_are_modified(exported_root):
    frames = LeRobotDataset(DEFAULT_REPO_ID, root=exported_root).hf_dataset.with_format("numpy")[:]
    episode = np.asarray(frames["episode_index"])
    success = np.asarray(frames["next.success"]).reshape(-1)
    done = np.asarray(frames["next.done"]).reshape(-1)
    for e in np.unique(episode):
        rows = episode == e
        assert done[rows][-1] and not done[rows][:-1].any()
        assert success[rows][-1]  # only successful episodes are kept by default
    original = np.asarray(frames["next.original_reward"]).reshape(-1)
    reward = np.asarray(frames["next.reward"]).reshape(-1)
    first = np.flatnonzero(episode == 0)
    np.testing.assert_allclose(reward[first][1:], np.diff(original[first]), atol=1e-5)


def test_provenance_records_expert_counts_and_success_rate(exported_root):
    provenance = json.loads((exported_root / PROVENANCE_FILE).read_text())
    assert list(provenance["tasks"]) == EXPORT_TASKS
    assert provenance["demo_content"] == "state_action"
    assert provenance["kept_episodes"] == "successful only"
    for task, record in provenance["tasks"].items():
        assert (
            record["expert"] == "ppo"
        )  # the default: the committed PPO expert, its manifest's facts recorded
        details = record["expert_details"]
        assert details["manifest"] == f"experts/metaworld/{task}/manifest.json"
        assert details["accepted"] and details["gate_success_rate"] >= 0.9
        assert record["kept"] == EXPORT_EPISODES
        assert record["attempted"] >= record["kept"]
        assert record["success_rate"] == pytest.approx(record["successes"] / record["attempted"])


def test_loads_through_lerobot_trains_dataset_factory_and_sampler(exported_root):
    """What ``lerobot-train --dataset.repo_id=... --dataset.root=...`` builds (factory, delta indices, sampler)."""
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.datasets.factory import make_dataset
    from lerobot.datasets.sampler import EpisodeAwareSampler
    from lerobot.policies.act.configuration_act import ACTConfig

    config = TrainPipelineConfig(
        dataset=DatasetConfig(repo_id=DEFAULT_REPO_ID, root=str(exported_root)),
        policy=ACTConfig(device="cpu", chunk_size=8, n_action_steps=8),
    )
    dataset = make_dataset(config)
    sampler = EpisodeAwareSampler(
        dataset.meta.episodes["dataset_from_index"], dataset.meta.episodes["dataset_to_index"], shuffle=True
    )
    batch = next(iter(torch.utils.data.DataLoader(dataset, batch_size=4, sampler=sampler)))
    assert batch["action"].shape == (4, 8, 4) and batch["action_is_pad"].shape == (4, 8)
    assert batch["observation.state"].shape == (4, 39) and len(batch["task"]) == 4


def test_rerun_skips_finished_work(exported_root, tmp_path, monkeypatch):
    """A finished dataset is left as it is, and a root whose tasks' parts are finished is aggregated from them:
    nothing is rolled out again (one worker: the rollouts run in this process, where the patch is)."""
    import shutil

    def fail(*args, **kwargs):
        raise AssertionError("a finished task was rolled out again")

    monkeypatch.setattr(export, "rollout_episode", fail)
    before = {str(f): f.stat().st_mtime_ns for f in exported_root.rglob("*")}
    settings = ExportSettings(episodes=EXPORT_EPISODES)
    assert export_dataset(EXPORT_TASKS, exported_root, settings, workers=1) == exported_root
    assert {str(f): f.stat().st_mtime_ns for f in exported_root.rglob("*")} == before
    root = tmp_path / "from_parts"  # the parts only: a killed export after its last task, before the merge
    shutil.copytree(export.parts_dir_for(exported_root), export.parts_dir_for(root))
    export_dataset(EXPORT_TASKS, root, settings, workers=1)
    assert (
        LeRobotDataset(DEFAULT_REPO_ID, root=root).meta.total_episodes == len(EXPORT_TASKS) * EXPORT_EPISODES
    )


def test_interrupted_export_leaves_the_previous_dataset_readable_and_resumes(
    exported_root, tmp_path, monkeypatch
):
    """Extend a copy of the dataset by one task, crash mid-task, check, then resume."""
    import shutil

    root = tmp_path / "dcrl_metaworld"
    shutil.copytree(exported_root, root)
    shutil.copytree(export.parts_dir_for(exported_root), export.parts_dir_for(root))
    real_rollout = export.rollout_episode
    calls = {"n": 0}

    def crash_on_second_episode(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real_rollout(*args, **kwargs)

    monkeypatch.setattr(export, "rollout_episode", crash_on_second_episode)
    tasks = [*EXPORT_TASKS, "button-press-v3"]
    settings = ExportSettings(episodes=EXPORT_EPISODES)
    with pytest.raises(KeyboardInterrupt):
        export_dataset(tasks, root, settings, workers=1)
    assert LeRobotDataset(DEFAULT_REPO_ID, root=root).meta.total_episodes == 4  # the old dataset, intact

    finished = {
        t: (export.parts_dir_for(root) / t / export.PART_RECORD_FILE).stat().st_mtime_ns for t in EXPORT_TASKS
    }
    rolled_out = []  # the task of every episode the resume rolls out

    def counting(env, *args, **kwargs):
        rolled_out.append(env.unwrapped.task)
        return real_rollout(env, *args, **kwargs)

    monkeypatch.setattr(export, "rollout_episode", counting)
    export_dataset(tasks, root, settings, workers=1)
    resumed = LeRobotDataset(DEFAULT_REPO_ID, root=root)
    assert resumed.meta.total_episodes == 6
    # only the interrupted task is rolled out again, from its start; the finished tasks' parts are untouched
    assert set(rolled_out) == {"button-press-v3"} and len(rolled_out) >= EXPORT_EPISODES
    assert {
        t: (export.parts_dir_for(root) / t / export.PART_RECORD_FILE).stat().st_mtime_ns for t in EXPORT_TASKS
    } == finished
    assert list(json.loads((root / PROVENANCE_FILE).read_text())["tasks"]) == tasks


def test_other_settings_on_the_same_root_are_refused(exported_root):
    with pytest.raises(ValueError, match="other settings"):
        export_dataset(
            EXPORT_TASKS, exported_root, ExportSettings(episodes=EXPORT_EPISODES, action_noise_std=0.5)
        )


def test_state_only_and_noisy_demonstrators(tmp_path):
    clean = export_dataset(["reach-v3"], tmp_path / "clean", ExportSettings(episodes=1, keep_failures=True))
    noisy_settings = ExportSettings(episodes=1, keep_failures=True, action_noise_std=0.5, state_only=True)
    noisy = export_dataset(["reach-v3"], tmp_path / "noisy", noisy_settings)
    clean_bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, clean)
    noisy_bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, noisy)
    assert (clean_bank.dim, noisy_bank.dim) == (43, 39)  # state-only demonstrations carry no action
    description = metaworld_tasks.task_description("reach-v3")
    rng = np.random.default_rng(0)
    clean_demo = clean_bank.sample(description, 1, rng, max_len=500).demos[0]
    noisy_demo = noisy_bank.sample(description, 1, rng, max_len=500).demos[0]
    np.testing.assert_array_equal(clean_demo[0, :39], noisy_demo[0, :39])  # same seed, same initial state
    assert not np.allclose(clean_demo[1, :39], noisy_demo[1, :39])  # the noisy demonstrator moved elsewhere


def test_an_unrelated_existing_directory_is_never_replaced(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(FileExistsError, match="was not written by lerobot-dcrl-export"):
        export_dataset(["reach-v3"], tmp_path / "mine", ExportSettings(episodes=1), workers=1)
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


def test_unknown_expert_and_task_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown expert kind 'ppo-oracle'"):
        export_dataset(
            ["reach-v3"], tmp_path / "x", ExportSettings(episodes=1, expert="ppo-oracle"), workers=1
        )
    with pytest.raises(ValueError, match="unknown Meta-World task 'reach-v1'"):
        export_dataset(["reach-v1"], tmp_path / "y", ExportSettings(episodes=1))


def test_dataset_card_describes_the_dataset(exported_root):
    card = (exported_root / "README.md").read_text()
    assert "**metaworld** benchmark" in card and "LeRobotDataset(" in card
    for task in EXPORT_TASKS:
        gate = json.loads((exported_root / PROVENANCE_FILE).read_text())["tasks"][task]["expert_details"]
        expert = f"ppo (gate {gate['gate_success_rate']:.0%})"
        assert f"| {task} | {metaworld_tasks.task_description(task)} | {expert} | {EXPORT_EPISODES} |" in card
    assert "`observation.state` float32 (39,)" in card and "Rebuilt with:" in card


def test_push_to_hub_sends_the_dataset_with_its_card(exported_root, monkeypatch):
    """Never contacts the Hub: LeRobot's push_to_hub is replaced by a recorder of its arguments."""
    calls = []
    monkeypatch.setattr(
        LeRobotDataset, "push_to_hub", lambda self, **kwargs: calls.append((self.repo_id, kwargs))
    )
    export.push_to_hub(exported_root, "someone/dcrl_metaworld_demos")
    ((repo_id, kwargs),) = calls
    assert repo_id == "someone/dcrl_metaworld_demos"
    assert "metaworld" in kwargs["tags"] and kwargs["license"] == "apache-2.0"
    assert "| reach-v3 |" in kwargs["dataset_description"]


def test_cli_records_its_command_in_the_provenance_and_card(tmp_path, capsys):
    export.main(
        ["--tasks", "reach", "--episodes", "1", "--dataset.root", str(tmp_path / "cli"), "--workers", "1"]
    )
    assert "reach-v3" in capsys.readouterr().out
    provenance = json.loads((tmp_path / "cli" / PROVENANCE_FILE).read_text())
    assert (
        provenance["command"]
        == f"lerobot-dcrl-export --tasks reach --episodes 1 --dataset.root {tmp_path / 'cli'} --workers 1"
    )
    assert provenance["command"] in (tmp_path / "cli" / "README.md").read_text()


def _returns(root, key="episode_discounted_returns", task="reach-v3"):
    return json.loads((root / PROVENANCE_FILE).read_text())["tasks"][task][key]


def test_noisy_demonstrators_have_lower_returns_on_the_same_seeds(tmp_path):
    clean = export_dataset(["reach-v3"], tmp_path / "c", ExportSettings(episodes=4, keep_failures=True))
    noisy = export_dataset(
        ["reach-v3"], tmp_path / "n", ExportSettings(episodes=4, keep_failures=True, action_noise_std=1.0)
    )
    assert len(_returns(clean, "episode_returns")) == len(_returns(noisy, "episode_returns")) == 4
    assert np.mean(_returns(noisy)) < np.mean(_returns(clean))  # discounted: the noisy demonstrator is slower


def test_domain_shifted_demonstrator_scales_and_delays_actions(tmp_path):
    settings = ExportSettings(episodes=1, keep_failures=True, action_scale=0.5, action_delay=3)
    shifted = export_dataset(["reach-v3"], tmp_path / "shifted", settings)
    actions = np.asarray(
        LeRobotDataset(DEFAULT_REPO_ID, root=shifted).hf_dataset.with_format("numpy")["action"]
    )
    assert not actions[:3].any() and actions[3:].any()  # nothing executed before the delay has passed
    unshifted = export_dataset(
        ["reach-v3"], tmp_path / "plain", ExportSettings(episodes=1, keep_failures=True)
    )
    plain = np.asarray(
        LeRobotDataset(DEFAULT_REPO_ID, root=unshifted).hf_dataset.with_format("numpy")["action"]
    )
    assert (
        np.abs(plain).max() == 1.0 and np.abs(actions).max() < 1.0
    )  # the expert saturates; halved, it does not


def test_demonstrator_variants_are_refused_for_discrete_actions():
    with pytest.raises(ValueError, match="demonstrator variants are for continuous actions"):
        ExportSettings(benchmark="maze", expert="planner", action_noise_std=0.3)


def test_the_card_marks_an_expert_below_the_gate():
    below = {"expert": "ppo", "expert_details": {"gate_success_rate": 0.86, "accepted": False}}
    assert expert_cell(below) == "ppo (gate 86%, below the gate)"
    assert expert_cell({"expert": "scripted", "expert_details": {"policy": "x"}}) == "scripted"


def test_a_subset_never_replaces_its_source(exported_root):
    """``--subset_of X --dataset.root X`` (or a root inside X) is refused before anything is written."""
    from datasets_build.export import subset_dataset

    before = sorted(p.relative_to(exported_root) for p in exported_root.rglob("*"))
    for root in (exported_root, exported_root / "inner"):
        with pytest.raises(ValueError, match=r"would replace it; choose a --dataset\.root outside it"):
            subset_dataset(exported_root, ["reach-v3"], root)
    assert sorted(p.relative_to(exported_root) for p in exported_root.rglob("*")) == before


def _assert_the_sources_frames_of(subset, source, task: str) -> None:
    """The subset holds exactly the source's episodes of ``task``: its frames, in order, and its task string."""
    cut, full = (LeRobotDataset(DEFAULT_REPO_ID, root=r) for r in (subset, source))
    description = metaworld_tasks.task_description(task)
    assert cut.meta.total_episodes == EXPORT_EPISODES and list(cut.meta.tasks.index) == [description]
    frames = full.hf_dataset.with_format("numpy")[:]
    task_rows = np.asarray(frames["task_index"]) == full.meta.tasks.loc[description, "task_index"]
    np.testing.assert_array_equal(
        np.stack(cut.hf_dataset.with_format("numpy")[:]["observation.state"]),
        np.stack(frames["observation.state"])[task_rows],
    )
    assert cut[0]["task"] == description


def test_a_subset_is_aggregated_from_the_sources_parts(exported_root, tmp_path, monkeypatch):
    """With the source's ``.parts`` there, the subset aggregates them (LeRobot's ``delete_episodes``, slow on a
    large dataset, is never called); its frames are the source's frames of the task."""
    from lerobot.datasets import dataset_tools

    from datasets_build.export import subset_dataset

    assert export.parts_dir_for(exported_root).is_dir()
    monkeypatch.setattr(dataset_tools, "delete_episodes", lambda *a, **k: pytest.fail("cut from the dataset"))
    monkeypatch.setattr(export, "rollout_episode", lambda *a, **k: pytest.fail("rolled out again"))
    subset = subset_dataset(exported_root, ["push-v3"], tmp_path / "push")
    _assert_the_sources_frames_of(subset, exported_root, "push-v3")
    provenance = json.loads((subset / PROVENANCE_FILE).read_text())
    assert list(provenance["tasks"]) == ["push-v3"] and provenance["subset_of"] == str(
        exported_root.resolve()
    )


def test_a_subset_is_built_from_the_dataset_without_its_parts(exported_root, tmp_path, monkeypatch):
    """With the source's ``.parts`` gone, the subset is cut from the dataset (LeRobot's ``delete_episodes``):
    nothing is rolled out again, no ``.parts`` appears, and its frames are the source's frames of the task."""
    import shutil

    from datasets_build.export import subset_dataset

    source = tmp_path / "source"
    shutil.copytree(exported_root, source)
    monkeypatch.setattr(export, "rollout_episode", lambda *a, **k: pytest.fail("rolled out again"))
    subset = subset_dataset(source, ["push-v3"], tmp_path / "push")
    assert not export.parts_dir_for(source).exists() and not export.parts_dir_for(subset).exists()
    _assert_the_sources_frames_of(subset, source, "push-v3")
    provenance = json.loads((subset / PROVENANCE_FILE).read_text())
    assert list(provenance["tasks"]) == ["push-v3"] and provenance["subset_of"] == str(source.resolve())
    assert subset_dataset(source, ["push-v3"], tmp_path / "push") == subset  # complete: nothing redone


def test_remove_parts_frees_the_second_copy_and_nothing_else(exported_root, tmp_path):
    """``--remove_parts`` deletes a finished export's ``.parts`` (the dataset still loads, to the same frames) and
    refuses, deleting nothing, when the parts hold something the exporter did not write or the root is not a
    finished export."""
    import shutil

    from datasets_build.export import remove_parts

    root = tmp_path / "copy"
    shutil.copytree(exported_root, root)
    shutil.copytree(export.parts_dir_for(exported_root), export.parts_dir_for(root))
    (export.parts_dir_for(root) / "my_notes.txt").write_text("mine")
    with pytest.raises(
        FileExistsError, match=r"holds \['my_notes.txt'\], not written by lerobot-dcrl-export"
    ):
        remove_parts(root)
    assert (export.parts_dir_for(root) / "my_notes.txt").is_file()
    assert all((export.parts_dir_for(root) / t / export.PART_RECORD_FILE).is_file() for t in EXPORT_TASKS)
    (export.parts_dir_for(root) / "my_notes.txt").unlink()
    size = sum(f.stat().st_size for f in export.parts_dir_for(root).rglob("*") if f.is_file())
    assert remove_parts(root) == size > 0
    assert not export.parts_dir_for(root).exists()
    kept, source = (
        LeRobotDataset(DEFAULT_REPO_ID, root=r).hf_dataset.with_format("numpy")[:]
        for r in (root, exported_root)
    )
    np.testing.assert_array_equal(np.stack(kept["observation.state"]), np.stack(source["observation.state"]))
    assert remove_parts(root) == 0  # nothing left to remove
    with pytest.raises(ValueError, match="is not a finished export"):
        remove_parts(tmp_path / "nothing_here")


def test_the_exporter_deletes_only_the_staging_it_made(exported_root, tmp_path):
    """A user's ``R.incomplete/``, ``R.old/`` and an unmarked look-alike survive an export to ``R``; the marked
    staging a killed export left behind is removed."""
    import shutil

    from lerobot_dcrl.atomic import STAGING_MARKER

    root = tmp_path / "dcrl_metaworld"
    shutil.copytree(exported_root, root)
    shutil.copytree(export.parts_dir_for(exported_root), export.parts_dir_for(root))
    users = [tmp_path / "dcrl_metaworld.incomplete", tmp_path / "dcrl_metaworld.old",
             tmp_path / ".dcrl_metaworld.incomplete-mine"]  # fmt: skip
    for folder in users:
        folder.mkdir()
        (folder / "notes.txt").write_text("mine")
    stale = tmp_path / ".dcrl_metaworld.incomplete-killed"
    stale.mkdir()
    (stale / STAGING_MARKER).touch()
    export_dataset(["push-v3"], root, ExportSettings(episodes=EXPORT_EPISODES), workers=1)
    assert all((folder / "notes.txt").read_text() == "mine" for folder in users)
    assert not stale.exists()
    assert LeRobotDataset(DEFAULT_REPO_ID, root=root).meta.total_episodes == EXPORT_EPISODES
    leftovers = sorted(p.name for p in tmp_path.iterdir())
    assert leftovers == sorted(
        [root.name, root.name + ".parts", root.name + ".lock", *(f.name for f in users)]
    )


@pytest.mark.slow
def test_a_second_export_to_a_root_in_use_refuses_at_once(tmp_path):
    """Another live process holds the root's lock: the export refuses without writing; once that process is
    gone (killed, as a crash would), the lock is free again."""
    from lerobot_dcrl.atomic import exclusive

    root = tmp_path / "dcrl_metaworld"
    with lock_held_elsewhere(export.lock_file_for(root)):
        with pytest.raises(RuntimeError, match=r"dataset root .* is in use by another running process"):
            export_dataset(["push-v3"], root, ExportSettings(episodes=1), workers=1)
        assert not root.exists() and not export.parts_dir_for(root).exists()
    with exclusive(export.lock_file_for(root), "the root"):  # a killed holder leaves no stuck lock
        pass


def test_an_export_without_policy_inputs_is_refused_then_upgraded_by_its_export_command(
    exported_root, tmp_path
):
    """A dataset exported before provenance recorded ``policy_inputs``: the policy's reader refuses it in one line
    naming the fix, and re-running the export on it adds exactly the registry's ``policy_inputs`` (every other
    key as it was; nothing rolled out again)."""
    import shutil

    from lerobot_dcrl.demos.dataset import policy_inputs

    old = tmp_path / "old_export"
    shutil.copytree(exported_root, old)
    provenance = json.loads((old / PROVENANCE_FILE).read_text())
    recorded = provenance.pop("policy_inputs")
    (old / PROVENANCE_FILE).write_text(json.dumps(provenance))
    with pytest.raises(ValueError, match="re-run its export command"):
        policy_inputs(old)
    export_dataset(EXPORT_TASKS, old, ExportSettings(episodes=EXPORT_EPISODES), workers=1)
    upgraded = json.loads((old / PROVENANCE_FILE).read_text())
    assert upgraded == {**provenance, "policy_inputs": recorded}
    assert policy_inputs(old) == policy_inputs(exported_root)
