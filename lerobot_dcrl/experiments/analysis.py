"""What a trained dcrl policy does with demonstrations: embeddings for t-SNE (the paper's Figures 6, 21 and 22)
and the attention its encoder pays to each demonstration step (Figure 26).

- Time-averaged demonstrations: a collection's raw steps (state, action) averaged over its demonstrations and
  their valid time steps.
- Embeddings: the axial encoder's output (``DcrlNetwork.embed_demonstrations``, hidden_dim features per step)
  averaged the same way, for the trained policy (learned) and for an untrained one of the same configuration
  (random: the same architecture and normalization with freshly initialized weights).
- Attention received by a step: in the first temporal and the first cross-demonstration encoder layer, the
  attention weights on that step summed over heads and over the (valid) steps attending to it. (The paper sums
  "the self-attention outputs over the heads"; attention weights are our reading of it.)
"""

import copy
from pathlib import Path

import numpy as np
import torch

from lerobot_dcrl.demos.collection import DemonstrationCollection
from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.experiments.suite_result import ANALYSIS, Analysis, Attention, SuiteResult, Tsne
from lerobot_dcrl.extras import require
from lerobot_dcrl.modeling_dcrl import DcrlPolicy
from lerobot_dcrl.network.dcrl_network import DcrlNetwork


def sample_collections(
    bank: DemonstrationBank, tasks: list[str], per_task: int, n: int, max_len: int, seed: int = 0
) -> tuple[list[str], list[DemonstrationCollection]]:
    """``per_task`` collections of up to ``n`` demonstrations of each task string; (task of each, collections)."""
    rng = np.random.default_rng(seed)
    labels, collections = [], []
    for task in tasks:
        for _ in range(per_task):
            labels.append(task)
            collections.append(bank.sample(task, min(n, bank.n_available(task)), rng, max_len))
    return labels, collections


def _tensors(collection: DemonstrationCollection) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.from_numpy(collection.demos)[None].float(), torch.from_numpy(collection.lengths)[None].long()


def _valid_mean(values: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Mean over the valid steps of (n, T, d) values."""
    valid = np.arange(values.shape[1])[None, :] < lengths[:, None]
    return values[valid].mean(axis=0)


def time_averaged_demonstrations(collections: list[DemonstrationCollection]) -> np.ndarray:
    return np.stack([_valid_mean(c.demos, c.lengths) for c in collections])


@torch.no_grad()
def embeddings(policy: DcrlPolicy, collections: list[DemonstrationCollection]) -> np.ndarray:
    """(len(collections), hidden_dim): each collection's encoder output averaged over demonstrations and time."""
    rows = []
    for collection in collections:
        demos, lengths = _tensors(collection)
        encoded, _ = policy.network.embed_demonstrations(policy.prepare_demos(demos, lengths), lengths)
        rows.append(_valid_mean(encoded[0].numpy(), collection.lengths))
    return np.stack(rows)


def untrained_twin(policy: DcrlPolicy, seed: int = 0) -> DcrlPolicy:
    """The same policy (configuration, normalization) with freshly initialized network weights."""
    twin = copy.deepcopy(policy)
    torch.manual_seed(seed)
    twin.network = DcrlNetwork(policy.network.config).eval()
    return twin


def tsne(points: np.ndarray, seed: int = 0) -> np.ndarray:
    """2-D t-SNE of (N, d) points (scikit-learn; perplexity capped for small N)."""
    TSNE = require("sklearn.manifold", "the t-SNE of the report").TSNE  # noqa: N806
    perplexity = float(min(30, max(2, (len(points) - 1) // 3)))
    return TSNE(n_components=2, perplexity=perplexity, init="pca", random_state=seed).fit_transform(points)


@torch.no_grad()
def attention_received(policy: DcrlPolicy, collection: DemonstrationCollection) -> dict[str, np.ndarray]:
    """Per layer kind (``temporal``, ``cross_demonstration``): an (n, T) array, the attention each step of each
    demonstration receives in the first encoder layer of that kind (zero past each demonstration's end)."""
    layers = {"temporal": "time", "cross_demonstration": "demos"}
    captured: dict[str, tuple] = {}
    handles = []
    for name, axis in layers.items():
        layer = next(layer for layer in policy.network.encoder.layers if layer.axis == axis)
        attention = layer.block.attention

        def hook(module, args, output, name=name):
            captured[name] = (module, args)

        handles.append(attention.register_forward_hook(hook))
    try:
        embeddings(policy, [collection])
    finally:
        for handle in handles:
            handle.remove()
    n, steps = collection.lengths.shape[0], collection.demos.shape[1]
    valid = np.arange(steps)[None, :] < collection.lengths[:, None]  # (n, T)
    received = {}
    for name, (module, (queries, context, mask)) in captured.items():
        weights = module.weights(queries, context, mask).sum(dim=1)  # (N, Lq, Lk), summed over heads
        sequences_valid = torch.from_numpy(valid if layers[name] == "time" else valid.T)
        per_key = (weights * sequences_valid.unsqueeze(-1)).sum(dim=1).numpy()  # summed over valid queries
        received[name] = (per_key if layers[name] == "time" else per_key.T)[:n, :steps] * valid
    return received


# -- what the report draws: computed here from a checkpoint, stored as JSON beside the results ---------------
def representation_points(
    checkpoint: Path, dataset: Path, repo_id: str, task_strings: dict[str, str], per_task: int, n_demos: int
) -> Tsne:
    """2-D t-SNE points of ``per_task`` collections of each task (name -> task string): of the time-averaged
    demonstrations, of their random embedding and of the policy's learned one (supplementary 4.2.2)."""
    policy = DcrlPolicy.from_pretrained(checkpoint).eval()
    bank = DemonstrationBank.from_dataset(repo_id, dataset, list(task_strings.values()))
    labels, collections = sample_collections(
        bank, list(task_strings.values()), per_task, n_demos, policy.config.demo_max_len
    )
    panels = {
        "time-averaged demonstrations": time_averaged_demonstrations(collections),
        "random embedding": embeddings(untrained_twin(policy), collections),
        "learned embedding (DCRL)": embeddings(policy, collections),
    }
    name_of = {string: name for name, string in task_strings.items()}
    return Tsne(
        tuple(name_of[label] for label in labels),
        {name: tsne(points).tolist() for name, points in panels.items()},
    )


def maze_attention(checkpoint: Path, dataset: Path, repo_id: str, task: str, task_string: str) -> Attention:
    """The attention each step of a collection of ``task``'s demonstrations receives in the first temporal and
    the first cross-demonstration encoder layer (supplementary 5.4, Figure 26), with the demonstrations."""
    policy = DcrlPolicy.from_pretrained(checkpoint).eval()
    bank = DemonstrationBank.from_dataset(repo_id, dataset, [task_string])
    _, (collection,) = sample_collections(
        bank, [task_string], 1, min(3, bank.n_available(task_string)), policy.config.demo_max_len
    )
    lengths = collection.lengths.tolist()
    return Attention(
        task,
        [collection.demos[i, :length].tolist() for i, length in enumerate(lengths)],
        {
            name: [w[:length].tolist() for w, length in zip(weights, lengths, strict=True)]
            for name, weights in attention_received(policy, collection).items()
        },
    )


def analyse(setting, checkpoint: Path) -> Path:
    """``<work>/results/analysis.json``: the t-SNE points of the test tasks and, on the mazes, the attention
    picture, for the DCRL checkpoint ``checkpoint`` (the few-shot experiment's); what the report draws."""
    repo_id = setting.bench.repo_id
    tests = {task: setting.task_string(task) for task in setting.test_tasks}
    dataset = setting.work / "data" / "plain"
    per_task = 4 if setting.scale.name == "smoke" else 20
    tsne = representation_points(checkpoint, dataset, repo_id, tests, per_task, max(setting.scale.n_demos))
    attention = None
    if setting.benchmark == "maze":
        first = setting.test_tasks[0]
        attention = maze_attention(checkpoint, dataset, repo_id, first, tests[first])
    analysis = Analysis(str(checkpoint), tsne, attention)
    return SuiteResult.of_setting(setting, ANALYSIS, analysis=analysis).write(setting.work)
