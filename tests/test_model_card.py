"""Every dcrl checkpoint's model card: what it is, how to install and evaluate it with demonstrations, its
training data and budget, the BibTeX (offline: nothing here reaches the Hub)."""

from types import SimpleNamespace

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
    assert DcrlPolicy.from_pretrained(tmp_path / "rl") is not None  # the card does not disturb loading
