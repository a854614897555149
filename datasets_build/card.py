"""The dataset card (README.md beside ``meta/``) of an exported dataset, made with LeRobot's card template.

It says what the dataset is (benchmark, tasks, experts with their success rates and attempted/kept counts,
features), how to load it, and the command that rebuilt it. ``push_to_hub`` sends the same card.
"""

import json
from pathlib import Path

from lerobot_dcrl.demos.dataset import PROVENANCE_FILE, check_dataset_root
from lerobot_dcrl.reporting.tables import markdown_table

PAPER = (
    "Dance, Perez and Cachet, Demonstration-Conditioned Reinforcement Learning for Few-Shot Imitation, "
    "ICML 2021 (PMLR 139)"
)
CITATION = """@inproceedings{dance2021demonstration,
  title={Demonstration-Conditioned Reinforcement Learning for Few-Shot Imitation},
  author={Dance, Christopher R. and Perez, Julien and Cachet, Th{\\'e}o},
  booktitle={International Conference on Machine Learning},
  year={2021}
}"""
LICENSE = "apache-2.0"


def card_kwargs(root: str | Path, repo_id: str) -> dict:
    """Template values for LeRobot's dataset card (also the keyword arguments of ``push_to_hub``)."""
    root = check_dataset_root(root)
    provenance = json.loads((root / PROVENANCE_FILE).read_text())
    info = json.loads((root / "meta" / "info.json").read_text())
    rows = [[task, r["description"], expert_cell(r), r["kept"], r["attempted"], f"{r['success_rate']:.0%}"]
            for task, r in provenance["tasks"].items()]  # fmt: skip
    features = [f"`{name}` {spec['dtype']} {tuple(spec['shape'])}" for name, spec in info["features"].items()]
    description = "\n".join(
        [
            f"Expert demonstrations of the **{provenance['benchmark']}** benchmark for DCRL few-shot imitation",
            "(lerobot_policy_dcrl). One episode per demonstration; the `task` string of every frame is the",
            f"task's description. Episodes kept: {provenance['kept_episodes']}; demonstrations are "
            f"{provenance['demo_content'].replace('_', '-')}. Totals: {info['total_episodes']} episodes, "
            f"{info['total_frames']} frames, {info['total_tasks']} tasks at {info['fps']} fps.",
            "",
            *markdown_table(
                ["task", "description", "expert", "kept", "attempted", "success when exporting"], rows
            ),
            "",
            "Features: " + ", ".join(features) + ".",
            "",
            "Load it (offline, from a local copy):",
            "```python",
            "from lerobot.datasets.lerobot_dataset import LeRobotDataset",
            f'dataset = LeRobotDataset("{repo_id}", root="path/to/this/dataset")',
            "```",
            "",
            f"Rebuilt with: `{provenance.get('command', 'lerobot-dcrl-export (command not recorded)')}`; export settings: "
            f"`{json.dumps(provenance['settings'])}`; per-task records (with each expert's details, for `ppo` its",
            f"manifest in lerobot_policy_dcrl's `experts/`) in `{PROVENANCE_FILE}`.",
        ]
    )
    return {
        "dataset_description": description,
        "paper": PAPER,
        "citation_bibtex": CITATION,
        "license": LICENSE,
    }


def expert_cell(record: dict) -> str:
    """The expert of a task as the card shows it: a PPO expert with its gate success (and if it is below the
    gate, so that a reader never mistakes it for an accepted expert)."""
    details = record.get("expert_details", {})
    if "gate_success_rate" not in details:
        return record["expert"]
    below = "" if details.get("accepted", True) else ", below the gate"
    return f"{record['expert']} (gate {details['gate_success_rate']:.0%}{below})"


def card_tags(root: str | Path) -> list[str]:
    provenance = json.loads((check_dataset_root(root) / PROVENANCE_FILE).read_text())
    return ["dcrl", "few-shot-imitation", provenance["benchmark"]]


def write_card(root: str | Path, repo_id: str) -> Path:
    """Write ``README.md`` beside ``meta/`` (LeRobot's template filled with this dataset's facts)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.datasets.utils import create_lerobot_dataset_card

    meta = LeRobotDatasetMetadata(repo_id, root=check_dataset_root(root))
    card = create_lerobot_dataset_card(
        tags=card_tags(root), dataset_info=meta.info, repo_id=repo_id, **card_kwargs(root, repo_id)
    )
    path = Path(root) / "README.md"
    card.save(str(path))
    return path
