"""Uploading a ``dcrl`` checkpoint to the Hugging Face Hub, as ``lerobot-train --policy.push_to_hub`` does.

``lerobot-train`` pushes its own checkpoints (with this plugin's model card: ``DcrlPolicy.generate_model_card``).
The plugin's other trainers (``lerobot-dcrl-rl``, ``lerobot-dcrl-finetune``, ``lerobot-dcrl-reptile``) take the
same ``--policy.push_to_hub`` and ``--policy.repo_id`` and push their final ``pretrained_model`` folder: the
policy, its processors and its model card (``README.md``), in one commit. The token is the one of
``huggingface-cli login`` (or ``HF_TOKEN``); it is never printed or logged.
"""

from pathlib import Path

UPLOADED = ("*.json", "*.safetensors", "README.md")  # what --policy.path loads, and the card


def check_push(push_to_hub: bool, repo_id: str | None, group: str = "policy") -> None:
    """Before any work: a push needs a Hub id ``<user>/<name>`` (``group``: ``policy`` for a model,
    ``dataset`` for the exporter's dataset; the flags are ``--<group>.push_to_hub`` and ``--<group>.repo_id``)."""
    if push_to_hub and (not repo_id or repo_id.count("/") != 1 or repo_id.startswith("local/")):
        raise ValueError(
            f"--{group}.push_to_hub=true needs --{group}.repo_id=<user>/<name> (the Hub {'model' if group == 'policy' else group} "
            f"repository), got {repo_id!r}"
        )


def push_pretrained_model(directory: Path, repo_id: str, private: bool | None = None) -> str:
    """Upload the ``pretrained_model`` folder ``directory`` to the model repository ``repo_id`` (created if
    needed); returns the commit's URL."""
    from huggingface_hub import HfApi

    check_push(True, repo_id)
    if not (Path(directory) / "README.md").is_file():
        raise FileNotFoundError(
            f"{directory} has no model card (README.md); save it with its training summary"
        )
    api = HfApi()
    repo_id = api.create_repo(repo_id=repo_id, repo_type="model", private=private, exist_ok=True).repo_id
    commit = api.upload_folder(
        repo_id=repo_id, repo_type="model", folder_path=str(directory), allow_patterns=list(UPLOADED),
        commit_message="Upload dcrl policy, processors and model card",
    )  # fmt: skip
    print(f"pushed {directory} to https://huggingface.co/{repo_id}")
    return str(commit.commit_url)
