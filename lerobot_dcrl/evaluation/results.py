"""Typed views of the results the experiments write: one home for their keys.

``protocol.json`` (``lerobot-dcrl-eval``) and the rows of ``results/*.json`` stay JSON on disk; readers take
them through these classes (``ProtocolResult.load(path).at(n).across_tasks.success``) instead of walking
``["per_n"][str(n)]["across_tasks"]["success"]["mean_of_means"]`` by string, and pool episodes with one
``Measured.pooled``.
"""

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_dcrl.evaluation.protocol import success_interval

METRICS = ("success", "discounted_return", "return", "solved_at_first_step")  # their names in the JSON
_ATTRIBUTES = {"success": "success", "discounted_return": "discounted_return", "return": "undiscounted_return",
               "solved_at_first_step": "solved_at_first_step"}  # fmt: skip


@dataclass(frozen=True)
class Statistic:
    """A metric over one task's episodes: mean, standard deviation (success: also its 95% Wilson interval)."""

    mean: float
    std: float
    ci95: tuple[float, float] | None = None

    @classmethod
    def from_json(cls, stored: Mapping) -> "Statistic":
        ci95 = stored.get("ci95")
        return cls(float(stored["mean"]), float(stored["std"]), None if ci95 is None else (ci95[0], ci95[1]))


@dataclass(frozen=True)
class Outcomes:
    """Every episode of one task's evaluation (the protocol's ``outcomes``, ``protocol.task_summary``): its seed
    and figures, one column each (``seed``, ``success``, ``solved_at_first_step``, ``return``,
    ``discounted_return``; the baselines' also ``episode_length``), in the order the episodes ran. Read through
    the properties; ``columns`` is the stored form, re-stored as it is."""

    columns: Mapping[str, Sequence[float]]

    def __post_init__(self):
        lengths = {key: len(values) for key, values in self.columns.items()}
        if not {"seed", "success"} <= set(lengths) or len(set(lengths.values())) != 1:
            raise ValueError(f"outcomes need seed and success columns of one length: {lengths}")

    def __len__(self) -> int:
        return len(self.columns["seed"])

    @property
    def seeds(self) -> list[int]:
        return [int(s) for s in self.columns["seed"]]

    @property
    def success(self) -> np.ndarray:
        """(episodes,) bool."""
        return np.asarray(self.columns["success"], dtype=float) > 0

    @property
    def solved_at_first_step(self) -> np.ndarray:
        """(episodes,) bool: the floor's episodes."""
        return np.asarray(self.columns["solved_at_first_step"], dtype=float) > 0

    def column(self, name: str) -> np.ndarray:
        """Any stored column as floats (``return``, ``discounted_return``, ``episode_length``)."""
        return np.asarray(self.columns[name], dtype=float)

    @classmethod
    def concatenated(cls, parts: Sequence["Outcomes"]) -> "Outcomes":
        """The episodes of several tasks (their columns in common) as one."""
        keys = [k for k in parts[0].columns if all(k in p.columns for p in parts)]
        return cls({k: [v for p in parts for v in p.columns[k]] for k in keys})


@dataclass(frozen=True)
class TaskResult:
    """One task evaluated at one number of demonstrations (``protocol.task_summary``)."""

    episodes: int
    success: Statistic
    discounted_return: Statistic
    undiscounted_return: Statistic  # "return" in the JSON
    solved_at_first_step: Statistic  # the floor: episodes any policy solves
    outcomes: Outcomes | None = None  # every episode's seed and figures (None in older files)

    @property
    def successes(self) -> int:
        return round(self.success.mean * self.episodes)

    def metric(self, name: str) -> Statistic:
        """A metric by its JSON name (``success``, ``discounted_return``, ``return``, ``solved_at_first_step``)."""
        return getattr(self, _ATTRIBUTES[name])

    @classmethod
    def from_json(cls, stored: Mapping) -> "TaskResult":
        return cls(
            episodes=int(stored["episodes"]),
            success=Statistic.from_json(stored["success"]),
            discounted_return=Statistic.from_json(stored["discounted_return"]),
            undiscounted_return=Statistic.from_json(stored["return"]),
            solved_at_first_step=Statistic.from_json(stored["solved_at_first_step"]),
            outcomes=None if stored.get("outcomes") is None else Outcomes(stored["outcomes"]),
        )


@dataclass(frozen=True)
class AcrossTasks:
    """The tasks of one n together (``protocol.across_tasks``): means of the per-task means; success also the
    95% interval of all their episodes pooled."""

    episodes: int
    success: float
    success_ci95: tuple[float, float]
    discounted_return: float
    undiscounted_return: float
    solved_at_first_step: float
    mean_of_stds: Mapping[str, float] = field(default_factory=dict)  # metric -> the mean of the per-task stds

    def mean(self, name: str) -> float:
        """A metric's mean of the per-task means, by its JSON name."""
        return getattr(self, _ATTRIBUTES[name])

    @classmethod
    def from_json(cls, stored: Mapping) -> "AcrossTasks":
        means = {m: float(stored[m]["mean_of_means"]) for m in METRICS}
        low, high = stored["success"]["ci95"]
        return cls(int(stored["episodes"]), means["success"], (low, high), means["discounted_return"],
                   means["return"], means["solved_at_first_step"],
                   {m: float(stored[m]["mean_of_stds"]) for m in METRICS})  # fmt: skip


def per_task_results(stored: Mapping) -> dict[str, TaskResult]:
    """A block of per-task summaries (``{"per_task": {task: summary}}``, as a protocol's n or a committed
    baseline stores them) as ``TaskResult``s."""
    return {task: TaskResult.from_json(summary) for task, summary in stored["per_task"].items()}


@dataclass(frozen=True)
class NResult:
    per_task: dict[str, TaskResult]
    across_tasks: AcrossTasks
    updates: dict[str, int] | None = None  # the fine-tuning experiment's: updates taken per task (else None)


@dataclass(frozen=True)
class ProtocolResult:
    """A ``protocol.json``: per number of demonstrations n, per task and across tasks."""

    per_n: dict[int, NResult]
    stored: Mapping = field(repr=False, default_factory=dict)  # the whole file (its settings, the policy)

    @classmethod
    def from_json(cls, stored: Mapping) -> "ProtocolResult":
        per_n = {
            int(n): NResult(
                per_task_results(result),
                AcrossTasks.from_json(result["across_tasks"]),
                {task: int(u) for task, u in result["updates"].items()} if "updates" in result else None,
            )
            for n, result in stored["per_n"].items()
            if result.get("per_task")
        }
        return cls(per_n, stored)

    @classmethod
    def load(cls, path: Path) -> "ProtocolResult":
        return cls.from_json(json.loads(Path(path).read_text()))

    def covers(self, n: int, tasks: Iterable[str]) -> bool:
        """Whether n was evaluated on every one of ``tasks`` (a stopped evaluation holds fewer)."""
        return n in self.per_n and set(tasks) <= set(self.per_n[n].per_task)

    def stored_task(self, n: int, task: str) -> Mapping:
        """One task's summary at n as the file stores it (``protocol.task_summary``), for a result that re-stores
        it (the fine-tuning experiment's per-task evaluations gathered into one ``per_n``)."""
        self.at(n).per_task[task]  # a clear error for a missing n, a KeyError for a missing task
        return self.stored["per_n"][str(n)]["per_task"][task]

    def at(self, n: int) -> NResult:
        if n not in self.per_n:
            raise KeyError(f"no result for n={n} demonstrations (evaluated: {sorted(self.per_n)})")
        return self.per_n[n]


@dataclass(frozen=True)
class Measured:
    """Episodes pooled over tasks: the numbers of one row of a results table."""

    episodes: int
    successes: int
    floor: float  # the share solved at their first step

    @property
    def success(self) -> float:
        return self.successes / self.episodes

    @property
    def success_ci95(self) -> list[float]:
        return success_interval(self.successes, self.episodes)

    @classmethod
    def pooled(cls, results: Iterable[TaskResult]) -> "Measured":
        results = list(results)
        if not results:
            raise ValueError("nothing to pool: no task results")
        episodes = sum(r.episodes for r in results)
        floor = sum(r.solved_at_first_step.mean * r.episodes for r in results) / episodes
        return cls(episodes, sum(r.successes for r in results), floor)

    @classmethod
    def from_outcomes(cls, outcomes: Iterable[Outcomes]) -> "Measured":
        """Pooled from per-episode outcomes, as a committed row's figures are re-derived."""
        outcomes = list(outcomes)
        if not outcomes or not sum(map(len, outcomes)):
            raise ValueError("nothing to pool: no episodes")
        pooled = Outcomes.concatenated(outcomes)
        return cls(len(pooled), int(pooled.success.sum()), float(pooled.solved_at_first_step.mean()))

    def row(self) -> dict:
        """The row keys the results files use: episodes, success, success_ci95, floor."""
        return {"episodes": self.episodes, "success": self.success, "success_ci95": self.success_ci95,
                "floor": self.floor}  # fmt: skip


@dataclass(frozen=True)
class ResultRow(Mapping):
    """A row of a results table (``results/*.json``): its figures as attributes (``row.success``,
    ``row.success_ci95``, ``row.floor``, ``row.episodes``) and its labels (benchmark, policy, split, demos, n,
    task, ...) as a read-only mapping (``row["policy"]``); a figure is not a label (``row["success"]`` is a
    KeyError), so renderers read every figure through one type."""

    labels: Mapping[str, object]  # benchmark, policy, split, demos, n, task, ... (what the row is of)
    episodes: int
    success: float
    success_ci95: tuple[float, float]
    floor: float | None  # the share of episodes solved at their first step ("floor" in the JSON)
    discounted_return: float | None = None
    undiscounted_return: float | None = None
    # (R - R_random) / (R_expert - R_random) of its mean return (``evaluation.normalised``; "normalised_return")
    normalised_return: float | None = None

    FIGURES = (
        "episodes",
        "success",
        "success_ci95",
        "floor",
        "discounted_return",
        "return",
        "normalised_return",
    )

    @classmethod
    def from_json(cls, stored: Mapping) -> "ResultRow":
        if "solved_at_first_step" in stored:
            raise ValueError(
                f"a results row stores the floor as 'floor', not 'solved_at_first_step': {dict(stored)}"
            )
        floor = stored.get("floor")
        low, high = stored["success_ci95"]
        return cls(
            labels={k: v for k, v in stored.items() if k not in cls.FIGURES},
            episodes=int(stored["episodes"]),
            success=float(stored["success"]),
            success_ci95=(low, high),
            floor=None if floor is None else float(floor),
            discounted_return=stored.get("discounted_return"),
            undiscounted_return=stored.get("return"),
            normalised_return=stored.get("normalised_return"),
        )

    @property
    def successes(self) -> int:
        return round(self.success * self.episodes)

    def __getitem__(self, label: str):
        return self.labels[label]

    def __iter__(self):
        return iter(self.labels)

    def __len__(self) -> int:
        return len(self.labels)
