"""Every dcrl checkpoint's model card: what it is, how to install and evaluate it with demonstrations, its
training data and budget, the BibTeX (offline: nothing here reaches the Hub)."""

from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from huggingface_hub import ModelCard
from lerobot.policies.factory import make_pre_post_processors

from lerobot_dcrl.modeling_dcrl import DcrlPolicy
from lerobot_dcrl.rl.checkpoint import save_pretrained_model

PRETRAINED_MAZE = "pretrained/dcrl_maze_cpu"


def test_lerobot_trains_card_is_the_plugins():
    policy = DcrlPolicy.from_pretrained(PRETRAINED_MAZE)
    card = policy.generate_model_card(
        "user/dcrl_maze", "dcrl", None, None, cfg=SimpleNamespace(steps=800, batch_size=256)
    )
    text = str(card)
    for needed in (
        "pip install lerobot_policy_dcrl",
        "observation.demos",
        "--env.type=dcrl_maze",
        "--env.n_demos=3",
        "--env.demo_repo_id=user/dcrl_maze",
        "800 steps at batch 256",
        "@inproceedings{dance2021dcrl",
        "4 discrete",
    ):
        assert needed in text, needed
    assert (
        card.data.library_name == "lerobot"
        and "dcrl" in card.data.tags
        and card.data.datasets == "user/dcrl_maze"
    )


def test_the_plugins_own_checkpoints_get_the_card_beside_their_weights(tmp_path):
    policy = DcrlPolicy.from_pretrained(PRETRAINED_MAZE)
    processors = make_pre_post_processors(policy.config, pretrained_path=PRETRAINED_MAZE)
    save_pretrained_model(tmp_path / "plain", policy, *processors)
    assert not (tmp_path / "plain" / "README.md").exists()  # no description, no card
    save_pretrained_model(
        tmp_path / "rl", policy, *processors, "RL stage: 1,000 frames on MAP01.", "local/dcrl_maze"
    )
    card = ModelCard.load(tmp_path / "rl" / "README.md")
    assert (
        "RL stage: 1,000 frames on MAP01." in card.text and "--env.demo_repo_id=local/dcrl_maze" in card.text
    )
    loaded = DcrlPolicy.from_pretrained(tmp_path / "rl").state_dict()  # the card does not disturb loading
    saved = policy.state_dict()
    assert loaded.keys() == saved.keys() and all(torch.equal(loaded[k], v) for k, v in saved.items())


def test_push_uploads_the_checkpoint_with_its_card_in_one_commit(monkeypatch):
    """Everything up to the network call: the repository made, the folder and files uploaded (HfApi's two
    calls recorded instead of sent)."""
    import fnmatch
    from pathlib import Path

    import pytest
    from huggingface_hub import HfApi

    from lerobot_dcrl.hub import UPLOADED, push_pretrained_model

    calls = {}
    monkeypatch.setattr(HfApi, "create_repo", lambda self, **kw: calls.setdefault("repo", kw) and SimpleNamespace(repo_id=kw["repo_id"]))  # fmt: skip
    monkeypatch.setattr(HfApi, "upload_folder", lambda self, **kw: calls.setdefault("upload", kw) and SimpleNamespace(commit_url="https://hf.co/c/1"))  # fmt: skip
    assert (
        push_pretrained_model(Path(PRETRAINED_MAZE), "someone/dcrl_maze", private=True) == "https://hf.co/c/1"
    )
    assert calls["repo"] == {
        "repo_id": "someone/dcrl_maze",
        "repo_type": "model",
        "private": True,
        "exist_ok": True,
    }
    upload = calls["upload"]
    assert upload["repo_id"] == "someone/dcrl_maze" and upload["repo_type"] == "model"
    sent = sorted(p.name for p in Path(upload["folder_path"]).iterdir()
                  if any(fnmatch.fnmatch(p.name, pattern) for pattern in upload["allow_patterns"]))  # fmt: skip
    assert {"README.md", "config.json", "model.safetensors", "policy_preprocessor.json"} <= set(sent)
    assert upload["allow_patterns"] == list(UPLOADED)
    with pytest.raises(ValueError, match=r"needs --policy\.repo_id=<user>/<name>"):
        push_pretrained_model(Path(PRETRAINED_MAZE), "local/dcrl_maze")


def test_a_held_out_experiments_policy_is_published_with_its_measured_tasks(tmp_path):
    """``pretrained`` publishes a fold's policy of few_shot_heldout: its weights unchanged, a card whose Measured
    section is the result's held-out rows of that fold and policy (not another's), and its budgets."""
    import json
    import shutil

    from lerobot_dcrl.experiments import pretrained

    source = Path(__file__).resolve().parent.parent / "pretrained" / "dcbc_mt_metaworld_fold1_cpu"
    checkpoint = shutil.copytree(source, tmp_path / "checkpoint")

    def row(fold, policy, task, demos, n, successes, **extra):
        return {"fold": fold, "split": "test", "task": task, "policy": policy, "demos": demos, "n": n, "episodes": 50,
                "success": successes / 50, "success_ci95": [0.1, 0.9], "floor": 0.0, **extra}  # fmt: skip

    report = {
        "rows": [row(2, "dcrl", "plate-slide-side-v3", "own", 1, 50), row(2, "dcrl", "plate-slide-side-v3", "other", 3, 5,
                 demo_task="pick-out-of-hole-v3"), row(2, "dcrl", "all", "none", 0, 3), row(1, "dcrl", "reach-v3", "own", 1, 7),
                 row(2, "dcbc_mt", "reach-v3", "own", 1, 9), {**row(2, "dcrl", "all", "own", 1, 11), "step": 300}],
        "claims": [], "summary": {}, "derangements": {"2": {}},
        "budgets": {"scale": "cpu", "bc": {"steps": 1200, "batch_size": 256}, "rl": {"frames": 180000, "n_envs": 16},
                    "paper_fraction_bc": 0.012},
    }  # fmt: skip
    results = tmp_path / "few_shot_metaworld.json"
    results.write_text(json.dumps(report))
    out = tmp_path / "published"
    pretrained.main([f"--policy.path={checkpoint}", "--benchmark=metaworld", "--fold=2", "--policy.name=dcrl",
                     f"--results={results}", f"--output_dir={out}", "--code=commit abc1234"])  # fmt: skip
    card = (out / "README.md").read_text()
    assert "--env.task=fold2 " in card  # its example evaluation is on its own fold's held-out tasks
    assert "| plate-slide-side-v3 | 1 of its own | 50 | 100.0% [10.0%, 90.0%] | 0.0% |" in card
    assert "| plate-slide-side-v3 | 3 of pick-out-of-hole-v3 | 50 | 10.0% [10.0%, 90.0%] | 0.0% |" in card
    assert "| all | none | 50 | 6.0% [10.0%, 90.0%] | 0.0% |" in card
    assert (
        "reach-v3" not in card.split("Measured")[-1]
    )  # another fold's and another policy's rows are not its
    assert (
        "behaviour cloning 1200 steps at batch 256" in card
        and "180,000 frames" in card
        and "commit abc1234" in card
    )
    loaded, saved = DcrlPolicy.from_pretrained(out), DcrlPolicy.from_pretrained(source)
    for name, value in saved.state_dict().items():
        assert torch.equal(loaded.state_dict()[name], value), name


def test_a_maze_study_policy_is_published_acting_as_it_was_measured(tmp_path):
    """``pretrained`` publishes a policy of maze_few_shot with the action selection its held-out rows were
    measured with written into its config (the training default is ``mode``), its example evaluation on the
    variant's held-out tasks, and a card of its rows beside the baselines, not another policy's."""
    import json
    import shutil

    from lerobot_dcrl.experiments import pretrained

    root = Path(__file__).resolve().parent.parent
    checkpoint = shutil.copytree(
        root / "pretrained" / "dcbc_mt_maze_hidden_goal_cpu", tmp_path / "checkpoint"
    )
    config = json.loads((checkpoint / "config.json").read_text())
    (checkpoint / "config.json").write_text(json.dumps({**config, "action_selection": "mode"}))
    report = json.loads((root / "results" / "maze_few_shot.json").read_text())
    assert {
        r["action_selection"] for r in report["rows"] if r["policy"] == "dcbc_mt" and r["split"] == "test"
    } == {"sample"}
    other = {
        **report["rows"][0],
        "policy": "no_demo_bc",
        "task": "all",
        "success": 0.0123,
        "action_selection": "mode",
    }
    report["rows"].append(other)
    results = tmp_path / "maze_few_shot.json"
    results.write_text(json.dumps(report))
    out = tmp_path / "published"
    assert set(report["variants"]) == {"paper", "hidden_goal"}
    with pytest.raises(SystemExit):  # which variant's rows the card takes is the user's to say
        pretrained.main([f"--policy.path={checkpoint}", "--benchmark=maze", "--policy.name=dcbc_mt",
                         f"--results={results}", f"--output_dir={out}"])  # fmt: skip
    assert not out.exists()
    pretrained.main([f"--policy.path={checkpoint}", "--benchmark=maze", "--policy.name=dcbc_mt", "--variant=hidden_goal",
                     f"--results={results}", f"--output_dir={out}", "--code=commit abc1234"])  # fmt: skip
    assert json.loads((out / "config.json").read_text())["action_selection"] == "sample"
    card = (out / "README.md").read_text()
    assert "--env.type=dcrl_maze --env.task=test_goals " in card
    assert "| test | dcbc_mt | own | 1 | sample | 200 | 64.0% [57.1%, 70.3%] | 2.5% |" in card
    assert "| test | baseline_planner | none | 0 | baseline | 200 | 100.0% [98.1%, 100.0%] | 2.5% |" in card
    assert "no_demo_bc" not in card and "1.2%" not in card  # another policy's rows are not its
    assert "`hidden_goal` variant" in card and "commit abc1234" in card and "LeRobot 0.7.1" in card
    assert (
        "83.5%" not in card and "75.0%" not in card
    )  # nor the paper variant's (its DCBC+MT own n=1, greedy)
    with pytest.raises(SystemExit):  # a published checkpoint is not replaced without --overwrite=true
        pretrained.main([f"--policy.path={checkpoint}", "--benchmark=maze", "--policy.name=dcbc_mt", "--variant=hidden_goal",
                         f"--results={results}", f"--output_dir={out}"])  # fmt: skip


def test_remeasure_replaces_only_the_cards_measured_section(tmp_path):
    """``pretrained --remeasure=true``: a published checkpoint evaluated again gets the result's rows in its card's
    Measured section; its weights, its training text and the rest of the card are kept."""
    import json
    import shutil

    from lerobot_dcrl.experiments import pretrained

    published = shutil.copytree(
        Path(__file__).resolve().parent.parent / "pretrained" / "dcrl_maze_cpu", tmp_path / "card"
    )
    before = (published / "README.md").read_text()
    weights = (published / "model.safetensors").read_bytes()
    row = {"benchmark": "maze", "policy": "dcrl", "split": "test", "demos": "other", "n": 3, "episodes": 200,
           "success": 0.125, "success_ci95": [0.08, 0.18], "floor": 0.03}  # fmt: skip
    other = {**row, "policy": "dcbc_mt", "success": 0.9}
    results = tmp_path / "demos_matter.json"
    results.write_text(json.dumps({"rows": [row, other]}))
    pretrained.main(["--remeasure=true", "--policy.name=dcrl", "--benchmark=maze", f"--results={results}",
                     f"--output_dir={published}"])  # fmt: skip
    after = (published / "README.md").read_text()
    assert pretrained.measured_section([row]) in after and "12.5%" in after and "90.0%" not in after
    cut = before.index("## Measured")
    assert after[:cut] == before[:cut]  # how it was trained: kept
    assert after[after.index("## Citation") :] == before[before.index("## Citation") :]
    assert (published / "model.safetensors").read_bytes() == weights


def test_an_rl_checkpoints_card_states_the_ppo_recipe_it_was_trained_with(tmp_path):
    """The published card of an RL checkpoint gives the PPO settings a recipe may change from Table 2, read from
    its ``rl_config.json`` (a setting the file predates counts as Table 2's); a BC checkpoint's says nothing."""
    import json

    from lerobot_dcrl.experiments.pretrained import rl_settings_text
    from lerobot_dcrl.rl.configuration_rl import RL_CONFIG_NAME

    assert rl_settings_text(tmp_path) == "" and rl_settings_text(None) == ""  # no rl_config.json: BC
    recipe = {"learning_rate": 1e-4, "actor_learning_rate": 1e-5, "actor_warmup_updates": 8, "bc_coef": 2.0,
              "value_warmup_updates": 2, "target_kl": 0.02, "initial_log_std": -2.0, "normalize_rewards": False}  # fmt: skip
    (tmp_path / RL_CONFIG_NAME).write_text(json.dumps({"ppo": recipe}))
    text = rl_settings_text(tmp_path)
    for flag in ("--ppo.actor_learning_rate=1e-05", "--ppo.actor_warmup_updates=8", "--ppo.bc_coef=2.0",
                 "--ppo.target_kl=0.02", "--ppo.initial_log_std=-2.0", "--ppo.bc_coef_decay=1.0"):  # fmt: skip
        assert flag in text, flag
    (tmp_path / RL_CONFIG_NAME).write_text(
        json.dumps({"ppo": {"learning_rate": 3e-4, "value_warmup_updates": 2}})
    )
    older = rl_settings_text(tmp_path)  # before the fine-tuning settings existed: Table 2's
    assert "--ppo.actor_warmup_updates=0" in older and "--ppo.target_kl=null" in older
    assert "--ppo.actor_learning_rate=0.0003" in older  # None: the rate it stands for
