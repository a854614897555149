"""As a new user would: lerobot-train --policy.type=dcrl, then lerobot-eval on dcrl_metaworld (real CLIs)."""

import json
import subprocess

import pytest

from datasets_build.export import DEFAULT_REPO_ID
from tests.bounds import fewest_successes
from tests.cli import BIN, REPO, lerobot_eval, lerobot_train, run_cli
from tests.conftest import MAZE_REPO_ID

pytestmark = pytest.mark.slow  # every test here starts a process


def test_lerobot_train_then_lerobot_eval(exported_root, tmp_path):
    checkpoint = lerobot_train(DEFAULT_REPO_ID, exported_root, tmp_path / "train")
    for name in ("config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json",
                 "policy_postprocessor.json"):  # fmt: skip
        assert (checkpoint / name).is_file(), name
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["type"] == "dcrl" and config["demo_content"] == "state_action"

    info = lerobot_eval(
        checkpoint, tmp_path / "eval", "--env.type=dcrl_metaworld", "--env.task=reach-v3", "--env.n_demos=2",
        f"--env.demo_root={exported_root}", "--env.episode_length=60", "--env.render_frames=false",
        "--env.render_size=32",
    )  # fmt: skip
    assert info["overall"]["n_episodes"] == 2
    (task,) = info["per_task"]
    assert task["task_group"] == "reach-v3" and len(task["metrics"]["successes"]) == 2


def test_maze_lerobot_train_then_lerobot_eval(maze_root, tmp_path):
    checkpoint = lerobot_train(MAZE_REPO_ID, maze_root, tmp_path / "train", "--policy.use_paper_state=false")
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["discrete_actions"] is True  # read from the dataset's int64 actions
    info = lerobot_eval(
        checkpoint, tmp_path / "eval", "--env.type=dcrl_maze", "--env.task=MAP51", "--env.n_demos=2",
        f"--env.demo_root={maze_root}", "--env.episode_length=40", "--env.render_size=32",
    )  # fmt: skip
    (task,) = info["per_task"]
    assert task["task_group"] == "MAP51" and len(task["metrics"]["successes"]) == 2
    assert (tmp_path / "eval" / "videos" / "MAP51_0" / "eval_episode_0.mp4").is_file()


def test_the_committed_pretrained_maze_checkpoint_loads_acts_and_re_measures_its_result(maze_root, tmp_path):
    """``pretrained/dcrl_maze_cpu`` runs under lerobot-eval with demonstrations of a held-out maze, and, re-measured
    with none on 3 episodes of each held-out maze (the protocol's first seeds), succeeds at least as often as its
    committed result (results/demos_matter.json: dcrl, test, none, 200 episodes) allows (``tests.bounds``)."""
    checkpoint = REPO / "pretrained" / "dcrl_maze_cpu"
    assert (checkpoint / "README.md").is_file() and json.loads((checkpoint / "config.json").read_text())[
        "type"
    ] == "dcrl"
    info = lerobot_eval(checkpoint, tmp_path / "eval1", "--env.type=dcrl_maze", "--env.task=MAP51",
                        "--env.n_demos=1", "--env.demo_repo_id=local/dcrl_maze", f"--env.demo_root={maze_root}",
                        "--env.episode_length=20", "--env.render_size=32")  # fmt: skip
    assert info["overall"]["n_episodes"] == 2
    committed = next(r for r in json.loads((REPO / "results" / "demos_matter.json").read_text())["rows"]
                     if (r["benchmark"], r["policy"], r["split"], r["demos"]) == ("maze", "dcrl", "test", "none"))  # fmt: skip
    run_cli([BIN / "lerobot-eval", f"--policy.path={checkpoint}", "--env.type=dcrl_maze", "--env.task=test",
             "--env.n_demos=0", "--env.render_size=32", "--eval.n_episodes=3", "--eval.batch_size=3",
             "--eval.use_async_envs=false", f"--output_dir={tmp_path / 'remeasured'}"])  # fmt: skip
    remeasured = json.loads((tmp_path / "remeasured" / "eval_info.json").read_text())
    successes = sum(sum(task["metrics"]["successes"]) for task in remeasured["per_task"])
    bound = fewest_successes(round(committed["success"] * committed["episodes"]), committed["episodes"], 30)
    assert remeasured["overall"]["n_episodes"] == 30 and successes >= bound, (
        f"{successes}/30 held-out-maze successes, under the {bound} its committed {committed['success']:.1%} allows"
    )
    forgot = subprocess.run(
        [BIN / "lerobot-eval", f"--policy.path={checkpoint}", "--env.type=dcrl_maze", "--env.task=MAP51",
         "--env.episode_length=20", "--env.render_size=32", "--eval.n_episodes=1", "--eval.batch_size=1",
         f"--output_dir={tmp_path / 'forgot'}"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert forgot.returncode != 0  # no --env.n_demos: refused, not no-demonstration figures
    assert (
        "takes demonstrations (max_demos=5), but the observation has no observation.demo_lengths"
        in forgot.stderr
    )
    assert not (tmp_path / "forgot" / "eval_info.json").exists()


REMEASURED_TASK, REMEASURED_EPISODES = "reach-v3", 10  # outcomes mixed on these seeds: 7 of 10 succeeded


def test_a_committed_heldout_cell_re_measures_episode_by_episode(exported_root, tmp_path):
    """``pretrained/dcbc_mt_metaworld_fold1_heldout_cpu`` runs under lerobot-eval without demonstrations, and, with
    one demonstration of its own on the held-out reach-v3, re-measures its committed cell (results/rl_vs_bc.json,
    the start's held-out row: 250 episodes with every episode's outcome) on the cell's first 10 recorded seeds,
    episode by episode: the same successes, at most 1 in 10 differing (floating-point sums may differ across
    CPUs); demonstrations are freshly exported by the committed expert at the cpu scale's settings (100 a task),
    so each episode draws the demonstration it drew then."""
    from datasets_build.export import ExportSettings, export_dataset
    from lerobot_dcrl.experiments.scales import get_scale

    checkpoint = REPO / "pretrained" / "dcbc_mt_metaworld_fold1_heldout_cpu"
    config = json.loads((checkpoint / "config.json").read_text())
    assert (
        (checkpoint / "README.md").is_file() and config["type"] == "dcrl" and not config["discrete_actions"]
    )
    info = lerobot_eval(checkpoint, tmp_path / "eval0", "--env.type=dcrl_metaworld", "--env.task=reach-v3",
                        "--env.n_demos=0", f"--env.demo_root={exported_root}", "--env.episode_length=30",
                        "--env.render_frames=false", "--env.render_size=32")  # fmt: skip
    assert info["overall"]["n_episodes"] == 2
    start = next(r for r in json.loads((REPO / "results" / "rl_vs_bc.json").read_text())["rows"]
                 if (r["arm"], r["split"]) == ("start", "test"))  # fmt: skip
    committed = start["per_task"][REMEASURED_TASK]["outcomes"]
    seeds = committed["seed"][:REMEASURED_EPISODES]
    assert seeds == list(range(1000, 1000 + REMEASURED_EPISODES))  # the protocol's (lerobot-eval's) seeds
    demos = export_dataset(
        [REMEASURED_TASK], tmp_path / "demos", ExportSettings(episodes=get_scale("cpu").episodes)
    )
    run_cli([BIN / "lerobot-eval", f"--policy.path={checkpoint}", "--env.type=dcrl_metaworld",
             f"--env.task={REMEASURED_TASK}", "--env.n_demos=1", f"--env.demo_root={demos}", "--env.render_frames=false",
             f"--eval.n_episodes={REMEASURED_EPISODES}", "--eval.batch_size=5", "--eval.use_async_envs=false",
             f"--output_dir={tmp_path / 'remeasured'}"])  # fmt: skip
    (remeasured,) = json.loads((tmp_path / "remeasured" / "eval_info.json").read_text())["per_task"]
    now = [float(s) for s in remeasured["metrics"]["successes"]]
    then = committed["success"][:REMEASURED_EPISODES]
    differing = [seed for seed, a, b in zip(seeds, now, then, strict=True) if a != b]
    assert 0 < sum(then) < REMEASURED_EPISODES  # a cell whose episodes differ, so that a change can show
    assert len(differing) <= REMEASURED_EPISODES // 10, (
        f"re-measured {now} on seeds {seeds}, committed {then}: seeds {differing} differ"
    )


def test_the_demonstration_swap_re_measures_fold_3s_door_close(tmp_path):
    """``lerobot_dcrl/experiments/studies/demonstration_swap.py`` on ``pretrained/dcbc_mt_metaworld_fold3_heldout_cpu``, door-close with one
    demonstration of faucet-open and one of its own (5 episodes each, the protocol's first seeds, demonstrations
    freshly exported by the committed experts): faucet-open's closes the door at least as often as its committed
    result allows (results/door_close_demonstration_swap.json: 20 of 20), its own less often, and every figure the
    script writes is there."""
    from datasets_build.export import ExportSettings, export_dataset

    committed = json.loads((REPO / "results" / "door_close_demonstration_swap.json").read_text())[
        "by_demo_task"
    ]
    demos = export_dataset(
        ["door-close-v3", "faucet-open-v3"], tmp_path / "demos", ExportSettings(episodes=2)
    )
    out = tmp_path / "swap.json"
    run_cli([BIN / "python", "-m", "lerobot_dcrl.experiments.studies.demonstration_swap", "--policy",
             REPO / "pretrained" / "dcbc_mt_metaworld_fold3_heldout_cpu", "--task", "door-close-v3",
             "--demo_tasks=[faucet-open-v3,door-close-v3]", "--demos", demos, "--episodes", "5", "--out", out])  # fmt: skip
    measured = json.loads(out.read_text())["by_demo_task"]
    assert set(measured["door-close-v3"]) == set(committed["door-close-v3"])
    faucet = committed["faucet-open-v3"]
    bound = fewest_successes(round(faucet["success"] * faucet["episodes"]), faucet["episodes"], 5)
    assert round(measured["faucet-open-v3"]["success"] * 5) >= bound
    assert measured["door-close-v3"]["success"] < measured["faucet-open-v3"]["success"]
