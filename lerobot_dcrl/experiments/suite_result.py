"""Typed views of the suite's results (``<work>/results/<experiment>.json``, ``lerobot-dcrl-experiment run``): one
home for their keys.

The suite (``experiments.suite.run_experiment``) and the analysis of its DCRL checkpoint
(``experiments.analysis.analyse``) write them through ``SuiteResult.to_json``; the report reads them through
``setting_results(work)`` (``results["few_shot"].entries["dcrl"].protocol.at(1)``) instead of walking
``["results"]["dcrl"]["protocol"]`` by string. The protocol inside each entry is the evaluation's own
``protocol.json``, typed by ``evaluation.results.ProtocolResult``.
"""

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

from lerobot_dcrl.atomic import write_json
from lerobot_dcrl.evaluation.results import ProtocolResult

RESULTS_DIR = "results"  # a setting's results: <work>/results/<experiment>.json
ANALYSIS = "analysis"  # the analysis file's experiment name (analysis.json: what the report draws)


def result_path(work: Path, experiment: str) -> Path:
    """Where a setting's result of ``experiment`` lies: ``<work>/results/<experiment>.json``."""
    return Path(work) / RESULTS_DIR / f"{experiment}.json"


@dataclass(frozen=True)
class Frames:
    """What an entry's training used (``frames`` in the JSON): behaviour-cloning samples and RL frames."""

    bc_samples: int  # BC samples (steps x batch; REPTILE's outer x inner updates x batch)
    rl_frames: int | None = None  # RL environment frames (None: no RL stage, as dcbc_mt and dcbc_reptile)

    @property
    def total(self) -> int:
        """BC samples plus RL frames: the report's frames column."""
        return self.bc_samples + (self.rl_frames or 0)

    @classmethod
    def from_json(cls, stored: Mapping) -> "Frames":
        rl_frames = stored.get("rl_frames")
        return cls(int(stored["bc_samples"]), None if rl_frames is None else int(rl_frames))

    def to_json(self) -> dict:
        return {
            "bc_samples": self.bc_samples,
            **({} if self.rl_frames is None else {"rl_frames": self.rl_frames}),
        }


@dataclass(frozen=True)
class Demonstrated:
    """The demonstrators' figures on one task over the episodes they attempted (``demos.dataset
    .demonstrator_figures``, from the exporter's provenance)."""

    success: float  # their success rate
    undiscounted_return: float  # their mean return ("return" in the JSON)
    discounted_return: float  # their mean discounted return (gamma 0.99)

    @classmethod
    def from_json(cls, stored: Mapping) -> "Demonstrated":
        return cls(float(stored["success"]), float(stored["return"]), float(stored["discounted_return"]))

    def to_json(self) -> dict:
        return {"success": self.success, "return": self.undiscounted_return,
                "discounted_return": self.discounted_return}  # fmt: skip


def demonstrated_per_task(stored: Mapping[str, Mapping]) -> dict[str, Demonstrated]:
    """Task -> its demonstrators' figures, from ``demonstrator_figures``' mapping (as stored)."""
    return {task: Demonstrated.from_json(figures) for task, figures in stored.items()}


@dataclass(frozen=True)
class SuiteEntry:
    """One method's or swept value's result in an experiment (``results[label]`` in the JSON)."""

    protocol: ProtocolResult  # its evaluation (the stored protocol.json; the fine-tuning's gathered per k)
    frames: Frames  # what its training used
    checkpoint: str | None = None  # the trained policy (the few-shot methods'; None for the others)
    # per test task, the demonstrators' figures (the domain-shift and suboptimal experiments'; else None)
    demonstrators: Mapping[str, Demonstrated] | None = None

    @classmethod
    def from_json(cls, stored: Mapping) -> "SuiteEntry":
        demonstrators = stored.get("demonstrators")
        return cls(ProtocolResult.from_json(stored["protocol"]), Frames.from_json(stored["frames"]),
                   stored.get("checkpoint"), None if demonstrators is None else demonstrated_per_task(demonstrators))  # fmt: skip

    def to_json(self) -> dict:
        stored = {"protocol": dict(self.protocol.stored), "frames": self.frames.to_json()}
        if self.checkpoint is not None:
            stored["checkpoint"] = self.checkpoint
        if self.demonstrators is not None:
            stored["demonstrators"] = {task: d.to_json() for task, d in self.demonstrators.items()}
        return stored


@dataclass(frozen=True)
class Tsne:
    """2-D t-SNE points of the test tasks' demonstration collections (``analysis.representation_points``)."""

    tasks: tuple[str, ...]  # the task of each point, in the points' order
    panels: Mapping[str, Sequence[Sequence[float]]]  # panel title -> one (x, y) point per collection

    @classmethod
    def from_json(cls, stored: Mapping) -> "Tsne":
        return cls(tuple(stored["tasks"]), dict(stored["panels"]))

    def to_json(self) -> dict:
        return {"tasks": list(self.tasks), "panels": dict(self.panels)}


@dataclass(frozen=True)
class Attention:
    """The attention each step of a collection of one maze's demonstrations receives (``analysis.maze_attention``)."""

    task: str  # the maze whose demonstrations are drawn
    demos: Sequence[Sequence[Sequence[float]]]  # the demonstrations, each (steps, state + action)
    # layer ("temporal", "cross_demonstration") -> per demonstration, the attention each of its steps receives
    weights: Mapping[str, Sequence[Sequence[float]]]

    @classmethod
    def from_json(cls, stored: Mapping) -> "Attention":
        return cls(str(stored["task"]), list(stored["demos"]), dict(stored["weights"]))

    def to_json(self) -> dict:
        return {"task": self.task, "demos": list(self.demos), "weights": dict(self.weights)}


@dataclass(frozen=True)
class Analysis:
    """What the report draws of the few-shot DCRL checkpoint (``analysis.json``'s ``results``)."""

    checkpoint: str  # the checkpoint analysed
    tsne: Tsne | None  # the t-SNE panels (None: not computed)
    attention: Attention | None = None  # the mazes' attention picture (None on Meta-World)

    @classmethod
    def from_json(cls, stored: Mapping) -> "Analysis":
        tsne, attention = stored.get("tsne"), stored.get("attention")
        return cls(str(stored["checkpoint"]), None if tsne is None else Tsne.from_json(tsne),
                   None if attention is None else Attention.from_json(attention))  # fmt: skip

    def to_json(self) -> dict:
        stored: dict = {"checkpoint": self.checkpoint}
        if self.tsne is not None:
            stored["tsne"] = self.tsne.to_json()
        if self.attention is not None:
            stored["attention"] = self.attention.to_json()
        return stored


@dataclass(frozen=True)
class SuiteResult:
    """One experiment's result on one setting (``<work>/results/<experiment>.json``): the setting it ran on and,
    per method or swept value, its evaluation and the frames its training used; the analysis file holds the
    analysis instead of entries."""

    experiment: str  # its name (suite.EXPERIMENTS, or ANALYSIS)
    benchmark: str  # "metaworld" or "maze"
    fold: int | None  # the Meta-World fold (None on the mazes)
    scale: Mapping[str, object]  # the scale's budgets as stored (asdict(scales.Scale)), shown as they are
    train_tasks: tuple[str, ...]  # the setting's training tasks
    test_tasks: tuple[str, ...]  # the setting's test tasks
    entries: Mapping[str, SuiteEntry] = field(default_factory=dict)  # "results": label -> its result
    analysis: Analysis | None = None  # the analysis file's "results" (None for an experiment)
    # the setting's directory it was read from (``load``: <work>/results/<experiment>.json; not stored)
    work: Path | None = field(default=None, compare=False)

    @property
    def scale_name(self) -> str:
        return str(self.scale["name"])

    @property
    def finetune_max_steps(self) -> int:
        """The fine-tuning's cap on updates at this scale."""
        return int(self.scale["finetune_max_steps"])

    @classmethod
    def of_setting(cls, setting, experiment: str, entries: Mapping[str, SuiteEntry] | None = None,
                   analysis: Analysis | None = None) -> "SuiteResult":  # fmt: skip
        """The result of ``experiment`` on a ``suite.Setting`` (its benchmark, fold, scale and tasks)."""
        return cls(experiment, setting.benchmark, setting.fold, asdict(setting.scale), tuple(setting.train_tasks),
                   tuple(setting.test_tasks), dict(entries or {}), analysis)  # fmt: skip

    @classmethod
    def from_json(cls, stored: Mapping, work: Path | None = None) -> "SuiteResult":
        missing = [k for k in ("experiment", "benchmark", "fold", "scale", "train_tasks", "test_tasks", "results")
                   if k not in stored]  # fmt: skip
        if missing:
            raise ValueError(f"not a suite result (no {', '.join(missing)}): keys {sorted(stored)}")
        results, analysis = stored["results"], stored["experiment"] == ANALYSIS
        return cls(str(stored["experiment"]), str(stored["benchmark"]), stored["fold"], dict(stored["scale"]),
                   tuple(stored["train_tasks"]), tuple(stored["test_tasks"]),
                   {} if analysis else {label: SuiteEntry.from_json(e) for label, e in results.items()},
                   Analysis.from_json(results) if analysis else None, work)  # fmt: skip

    @classmethod
    def load(cls, path: Path) -> "SuiteResult":
        """A stored result; its ``work`` is the setting's directory (``<work>/results/<experiment>.json``)."""
        path = Path(path)
        try:
            return cls.from_json(json.loads(path.read_text()), path.parent.parent)
        except KeyError as e:
            raise ValueError(f"{path}: a suite result without the key {e}") from None
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None

    def to_json(self) -> dict:
        results = self.analysis.to_json() if self.analysis is not None else {
            label: entry.to_json() for label, entry in self.entries.items()}  # fmt: skip
        return {"experiment": self.experiment, "benchmark": self.benchmark, "fold": self.fold,
                "scale": dict(self.scale), "train_tasks": list(self.train_tasks), "test_tasks": list(self.test_tasks),
                "results": results}  # fmt: skip

    def write(self, work: Path) -> Path:
        """Written (atomically) to ``<work>/results/<experiment>.json``; its path."""
        path = result_path(work, self.experiment)
        write_json(path, self.to_json())
        return path


def setting_results(work: Path) -> dict[str, SuiteResult]:
    """Experiment name -> its result, for one setting's work directory (every ``<work>/results/*.json``)."""
    files = sorted((Path(work) / RESULTS_DIR).glob("*.json"))
    if not files:
        raise FileNotFoundError(
            f"no results under {Path(work) / RESULTS_DIR}: run `lerobot-dcrl-experiment run ...` (its --work_root holds the setting's directory)"
        )
    return {f.stem: SuiteResult.load(f) for f in files}
