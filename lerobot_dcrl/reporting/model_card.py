"""The model card of every ``dcrl`` checkpoint: what the policy is, how to install and evaluate it (with the
demonstrations it needs), what it was trained on and at what budget, and the paper's BibTeX.

``DcrlPolicy.generate_model_card`` (what ``lerobot-train --policy.push_to_hub`` writes) and the plugin's own
checkpoints (RL stage, fine-tuning, REPTILE, GPU path: ``write_model_card`` beside the weights) use the same
template, ``lerobot_dcrl/templates/dcrl_model_card.md`` (packaged data, read with ``importlib.resources``).
"""

from importlib.resources import files
from pathlib import Path

from huggingface_hub import ModelCard, ModelCardData

from lerobot_dcrl.envs.benchmarks import Benchmark, get_benchmark

TEMPLATE = "dcrl_model_card.md"
CARD_FILE = "README.md"
BIBTEX = """@inproceedings{dance2021dcrl,
  title     = {Demonstration-Conditioned Reinforcement Learning for Few-Shot Imitation},
  author    = {Dance, Christopher R. and Perez, Julien and Cachet, Th{\\'e}o},
  booktitle = {Proceedings of the 38th International Conference on Machine Learning (ICML)},
  series    = {Proceedings of Machine Learning Research},
  volume    = {139},
  year      = {2021}
}"""


def eval_command(
    benchmark: Benchmark | None,
    repo_id: str | None,
    dataset_repo_id: str | None,
    eval_task: str | None = None,
) -> str:
    """An example ``lerobot-eval`` of the checkpoint with 3 demonstrations of each task of ``eval_task`` (default:
    fold 1's held-out tasks, or the held-out mazes) of ``benchmark`` (None: a dataset of another exporter)."""
    policy = repo_id or "<this checkpoint>"
    if benchmark is None:
        return (f"lerobot-eval --policy.path={policy} --env.type=<a dcrl env type> --env.n_demos=3 "
                "--env.demo_repo_id=<demonstrations of the tasks> --env.demo_root=<their local copy>")  # fmt: skip
    test = eval_task or benchmark.split(1 if benchmark.n_folds else None)[1]
    demos = dataset_repo_id or benchmark.repo_id
    options = " ".join(benchmark.env_options)
    return (f"lerobot-eval --policy.path={policy} --env.type={benchmark.env_type} --env.task={test} --env.n_demos=3 "
            f"--env.demo_repo_id={demos} --env.demo_root=<its local copy> {options} --eval.n_episodes=20 "
            "--eval.batch_size=10").replace("  ", " ")  # fmt: skip


def model_card(
    config,
    dataset_repo_id: str | None,
    training: str,
    repo_id: str | None = None,
    measured: str = "",
    eval_task: str | None = None,
    benchmark: str | None = None,
) -> ModelCard:
    """The card of a ``dcrl`` checkpoint of ``config``, trained as ``training`` says on ``dataset_repo_id``;
    ``measured``: a markdown section of its measured figures (episodes, 95% intervals, floor), if any;
    ``eval_task``: the ``--env.task`` of its example evaluation (``eval_command``); ``benchmark``: the benchmark
    of its training data (default: the one its config records from the dataset's provenance; None: another
    exporter's dataset)."""
    benchmark = benchmark or config.dataset_benchmark
    benchmark = None if benchmark is None else get_benchmark(benchmark)
    card_data = ModelCardData(
        license=config.license or "apache-2.0",
        library_name="lerobot",
        pipeline_tag="robotics",
        tags=sorted({"robotics", "lerobot", "dcrl", "few-shot-imitation", *(config.tags or [])}),
        model_name="dcrl",
        datasets=dataset_repo_id,
    )
    state = config.robot_state_feature
    action = config.action_feature
    context = {
        "title": f"dcrl{'' if benchmark is None else ' for ' + benchmark.env_type}: a demonstration-conditioned policy",
        "eval_command": eval_command(benchmark, repo_id, dataset_repo_id, eval_task),
        "training": training,
        "dataset": dataset_repo_id or "not recorded",
        "state": "not set" if state is None else f"{state.shape[0]}-dim" + (
            f" (the paper's {len(config.state_indices)} selected)" if config.use_paper_state and config.state_indices else ""),
        "actions": ("not set" if action is None else
                    f"{config.n_discrete_actions} discrete" if config.discrete_actions else f"{action.shape[0]}-dim continuous"),
        "demo_content": config.demo_content.replace("_", "-"),
        "demo_max_len": config.demo_max_len,
        "max_demos": config.max_demos,
        "history": "the whole episode" if config.history == "full" else f"the last {config.history_k} observations",
        "bibtex": BIBTEX,
        "measured": measured,
        **config.architecture(),
    }  # fmt: skip
    template = files("lerobot_dcrl").joinpath("templates", TEMPLATE).read_text(encoding="utf-8")
    return ModelCard.from_template(card_data, template_str=template, **context)


def write_model_card(
    directory: Path,
    config,
    dataset_repo_id: str | None,
    training: str,
    measured: str = "",
    eval_task: str | None = None,
    benchmark: str | None = None,
) -> Path:
    """``directory/README.md``: the card of the checkpoint saved there."""
    path = Path(directory) / CARD_FILE
    model_card(config, dataset_repo_id, training, config.repo_id, measured, eval_task, benchmark).save(
        str(path)
    )
    return path
