"""Every dcrl checkpoint's model card: what it is, how to install and evaluate it with demonstrations, its
training data and budget, the BibTeX (offline: nothing here reaches the Hub)."""

from types import SimpleNamespace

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
