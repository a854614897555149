"""The paper's experiments, each a function of a ``Setting`` (benchmark split at a scale) built from cached
stages (``lerobot_dcrl.experiments.stages``). Each writes ``<work>/results/<experiment>.json``: per method
or swept value, the evaluation protocol's results (supplementary 3.2) and the frames its training used.

Methods (names as in the paper): ``dcbc_mt`` (behaviour cloning, ``lerobot-train``), ``dcrl`` (the RL stage,
PPO from the ``dcbc_mt`` checkpoint: our route at reduced budgets; the paper trains DCRL by RL alone),
``dcbc_reptile`` (REPTILE meta-training, Table 4), ``no_demonstration`` (BC and RL with no demonstration).
"""

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_dcrl.demos.dataset import demonstrator_figures, read_provenance
from lerobot_dcrl.envs.benchmarks import Benchmark, get_benchmark
from lerobot_dcrl.evaluation.protocol import across_tasks
from lerobot_dcrl.evaluation.results import ProtocolResult
from lerobot_dcrl.experiments import stages
from lerobot_dcrl.experiments.scales import Scale
from lerobot_dcrl.experiments.suite_result import Frames, SuiteEntry, SuiteResult, demonstrated_per_task
from lerobot_dcrl.rl.checkpoint import read_metrics

FOLD_SEED = 0  # which training tasks the number-of-training-tasks experiment keeps
# the studies' policies trained by the RL stage (their cells' directories: Setting.cells_name)
RL_POLICIES = ("dcrl", "no_demo")


@dataclass(frozen=True)
class Setting:
    """One benchmark split (a Meta-World fold, or the mazes' MAP01-50 / MAP51-60) at one scale."""

    benchmark: str
    fold: int | None
    scale: Scale
    work: Path  # this setting's directory: every stage's output lives under it
    device: str = "cpu"
    # the tracking flags (--trackio.* with LeRobot 0.7, --wandb.* with 0.6.1) of every training stage
    tracking: tuple[str, ...] = ()
    # the (training, test) task specs, when not the benchmark's split (the mazes' hidden-goal variant's
    # `train_goals` / `test_goals`)
    split: tuple[str, str] | None = None
    # the export's demonstrations per task and its demonstrator options, when not the scale's PPO experts
    # (the hidden-goal variant: 20 a (maze, goal) task by the planner)
    episodes: int | None = None
    export_options: tuple[str, ...] = ()

    @property
    def bench(self) -> Benchmark:
        return get_benchmark(self.benchmark)

    @property
    def label(self) -> str:
        fold = f" fold {self.fold}" if self.fold is not None else ""
        return f"{self.benchmark}{fold}, {self.scale.name} scale"

    def _split(self) -> tuple[list[str], list[str]]:
        resolve = self.bench.resolve_tasks
        if self.split is not None:
            train, test = resolve(self.split[0]), resolve(self.split[1])
        else:
            train, test = map(resolve, self.bench.split(self.fold))
        return train[: self.scale.train_tasks], test[: self.scale.test_tasks]

    @property
    def train_tasks(self) -> list[str]:
        return self._split()[0]

    @property
    def test_tasks(self) -> list[str]:
        return self._split()[1]

    def task_string(self, task: str) -> str:
        return self.bench.task_description(task)

    # -- cached building blocks ---------------------------------------------------------------------------
    def demos(self, variant: str = "plain", *options: str, tasks: list[str] | None = None) -> Path:
        """Demonstrations of the training and test tasks (or ``tasks``) by the PPO experts (or the setting's
        demonstrator)."""
        tasks = tasks or [*self.train_tasks, *self.test_tasks]
        episodes = self.episodes or self.scale.episodes
        root = self.work / "data" / variant
        return stages.export(self.bench, tasks, episodes, root, *self.export_options, *options)

    def train_demos(self, variant: str = "plain", *options: str, tasks: list[str] | None = None) -> Path:
        """The training tasks' episodes only (no test-task demonstration is ever trained on)."""
        name = variant if tasks is None else f"{variant}_{len(tasks)}tasks"
        source = self.demos(variant, *options)
        return stages.subset(
            self.bench, source, tasks or self.train_tasks, self.work / "data" / f"{name}_train"
        )

    def bc(self, name: str, dataset: Path, *policy_options: str) -> Path:
        out = self.work / "train" / name
        return stages.behaviour_cloning(
            self.bench, dataset, out, self.scale.bc, self.device, *policy_options, tracking=self.tracking
        )

    def rl(self, name: str, start: Path, dataset: Path, tasks: list[str], *options: str) -> Path:
        out = self.work / "train" / name
        return stages.reinforcement_learning(
            self.bench,
            start,
            dataset,
            tasks,
            out,
            self.scale.rl,
            *self.scale.env_options,
            *self.tracking,
            *options,
        )

    def evaluate(
        self, name: str, policy: Path, demos: Path | None, n_demos=None, tasks=None, *options: str
    ) -> ProtocolResult:
        """``stages.protocol`` of ``policy`` under ``eval/<name>``: its ``protocol.json`` (what the suite's results
        embed)."""
        n_demos = list(n_demos if n_demos is not None else self.scale.n_demos)
        out = self.work / "eval" / name
        return stages.protocol(
            self.bench,
            policy,
            demos,
            tasks or self.test_tasks,
            n_demos,
            out,
            self.scale.evaluation,
            *self.scale.env_options,
            *options,
            in_process=True,  # many short evaluations: no LeRobot start-up for each
        )

    def rl_recipe_name(self, name: str) -> str:
        """``name`` tagged with the scale's RL recipe: the directory of an RL stage (``dcrl`` -> ``dcrl_r2`` at the
        ``cpu`` scale, whose earlier recipe's stages keep their plain names) or of an RL policy's cells."""
        return f"{name}_{self.scale.rl.recipe}" if self.scale.rl.recipe else name

    def cells_name(self, policy: str) -> str:
        """The directory of a study's cells of ``policy``: an RL policy's (``RL_POLICIES``) tagged with the scale's
        RL recipe like its stage, so that cells measured under an earlier recipe are never resumed or reported as
        this one's."""
        return self.rl_recipe_name(policy) if policy in RL_POLICIES else policy

    def rl_frames(self, name: str) -> int:
        return read_metrics(self.work / "train" / name)[-1].frames

    def bc_samples(self) -> int:
        return self.scale.bc.steps * self.scale.bc.batch_size

    def dcrl(
        self, name: str, dataset: Path, *policy_options: str, rl_options: tuple = ()
    ) -> tuple[Path, dict]:
        """BC (``train/<name>_bc``) then RL (``train/<rl_recipe_name(name)>``) on ``dataset``'s training tasks; the RL
        checkpoint and the frames of both."""
        bc = self.bc(f"{name}_bc", dataset, *policy_options)
        stage = self.rl_recipe_name(name)
        rl = self.rl(stage, bc, dataset, self._tasks_of(dataset), *rl_options)
        return rl, {"bc_samples": self.bc_samples(), "rl_frames": self.rl_frames(stage)}

    def _tasks_of(self, dataset: Path) -> list[str]:
        return list(read_provenance(dataset)["tasks"])


# -- the experiments ------------------------------------------------------------------------------------------
def few_shot_methods(s: Setting) -> dict[str, tuple[Path, dict]]:
    """The trained few-shot methods: method -> (checkpoint, frames its training used)."""
    train = s.train_demos()
    reptile = s.scale.reptile
    checkpoint = stages.reptile(s.bench, train, s.work / "train" / "dcbc_reptile", reptile)
    return {
        "dcrl": s.dcrl("dcrl", train),
        "dcbc_mt": (s.bc("dcrl_bc", train), {"bc_samples": s.bc_samples()}),
        "dcbc_reptile": (
            checkpoint,
            {"bc_samples": reptile.outer_updates * reptile.inner_updates * reptile.batch_size},
        ),
    }


def entry(protocol: ProtocolResult, frames: dict, **more) -> SuiteEntry:
    """One label's result: its evaluation, the frames its training used (``Setting.dcrl``'s) and ``more``
    (``checkpoint``, ``demonstrators``)."""
    return SuiteEntry(protocol, Frames(**frames), **more)


def few_shot(s: Setting) -> dict[str, SuiteEntry]:
    """Few-shot imitation (paper section 4.2): each method on the test tasks with n = 1..5 demonstrations."""
    return {
        method: entry(s.evaluate(f"few_shot/{method}", path, s.demos()), frames, checkpoint=str(path))
        for method, (path, frames) in few_shot_methods(s).items()
    }


def no_demonstration_policy(s: Setting) -> tuple[Path, dict]:
    """BC then RL with ``max_demos=0`` (cached; a stopped run resumes): the checkpoint and its frames."""
    return s.dcrl("no_demonstration", s.train_demos(), "--policy.max_demos=0")


def no_demonstration(s: Setting) -> dict[str, SuiteEntry]:
    """The no-demonstration policy (sections 4.7 and 5.5): trained and evaluated with no demonstration."""
    policy, frames = no_demonstration_policy(s)
    return {"no_demonstration": entry(s.evaluate("no_demonstration", policy, None, [0]), frames)}


def no_history(s: Setting) -> dict[str, SuiteEntry]:
    """The policy that sees only its last 4 observations instead of its whole history (section 4.8)."""
    policy, frames = s.dcrl("no_history", s.train_demos(), "--policy.history=last_k", "--policy.history_k=4")
    return {"no_history": entry(s.evaluate("no_history", policy, s.demos()), frames)}


def state_only(s: Setting) -> dict[str, SuiteEntry]:
    """Demonstrations of states only, no actions (a variant of the main paper; the supplementary has no section on it), in training and at test time."""
    data, train = s.demos("state_only", "--state_only=true"), s.train_demos("state_only", "--state_only=true")
    policy, frames = s.dcrl("state_only", train)
    return {"state_only": entry(s.evaluate("state_only", policy, data), frames)}


def dropout(s: Setting) -> dict[str, SuiteEntry]:
    """Demonstration dropout at test time (section 4.6): the few-shot DCRL policy, a fraction of each
    demonstration's steps removed; 0 is the few-shot experiment's."""
    policy, frames = s.dcrl("dcrl", s.train_demos())
    return {
        str(p): entry(
            s.evaluate(f"dropout/{p}", policy, s.demos(), None, None, f"--env.demo_dropout={p}"), frames
        )
        for p in s.scale.dropouts
    }


def domain_shift(s: Setting) -> dict[str, SuiteEntry]:
    """Demonstrations from a domain-shifted demonstrator at test time (section 4.4's other robot; here the
    Meta-World task with scaled and delayed actions, failures kept): the few-shot DCRL policy."""
    policy, frames = s.dcrl("dcrl", s.train_demos())
    options = (
        f"--action_scale={s.scale.action_scale}",
        f"--action_delay={s.scale.action_delay}",
        "--keep_failures=true",
    )
    shifted = s.demos("shifted", *options, tasks=s.test_tasks)
    demonstrators = demonstrated_per_task(demonstrator_figures(shifted))
    return {
        "shifted": entry(s.evaluate("domain_shift", policy, shifted), frames, demonstrators=demonstrators)
    }


def suboptimal(s: Setting) -> dict[str, SuiteEntry]:
    """Suboptimal demonstrators (section 4.5): Gaussian action noise sigma in training and test
    demonstrations (failures kept); DCRL's return against the demonstrators'."""
    results = {}
    for sigma in s.scale.sigmas:
        options = (f"--action_noise_std={sigma}", "--keep_failures=true")
        variant = f"sigma{sigma}"
        policy, frames = s.dcrl(variant, s.train_demos(variant, *options))
        data = s.demos(variant, *options)
        demonstrators = demonstrated_per_task(demonstrator_figures(data, s.test_tasks))
        results[str(sigma)] = entry(s.evaluate(variant, policy, data), frames, demonstrators=demonstrators)
    return results


def n_train_tasks(s: Setting) -> dict[str, SuiteEntry]:
    """Number of training tasks (Meta-World, section 4.2.2): DCRL trained on a random subset of the fold's."""
    rng = np.random.default_rng(FOLD_SEED)
    results = {}
    for count in s.scale.train_task_counts:
        tasks = sorted(rng.choice(s.train_tasks, size=min(count, len(s.train_tasks)), replace=False).tolist())
        policy, frames = s.dcrl(f"tasks{count}", s.train_demos(tasks=tasks))
        results[str(count)] = entry(s.evaluate(f"tasks{count}", policy, s.demos()), frames)
    return results


def finetuning(s: Setting) -> dict[str, SuiteEntry]:
    """Few-shot imitation with fine-tuning (supplementary 3.3): each of the scale's ``finetune_methods``
    fine-tuned on the k demonstrations of each test task, then evaluated on that task with those k."""
    results = {}
    methods = few_shot_methods(s)
    for method in s.scale.finetune_methods:
        start, frames = methods[method]
        per_k = {}
        for k in s.scale.finetune_ks:
            demos = stages.export(s.bench, s.test_tasks, k, s.work / "data" / f"fewshot_k{k}")
            per_task, updates = {}, {}
            for task in s.test_tasks:
                out = s.work / "finetune" / method / f"k{k}" / task
                tuned = stages.finetune(
                    s.bench,
                    start,
                    demos,
                    task,
                    out,
                    s.scale.bc.batch_size,
                    s.scale.finetune_max_steps,
                )
                done = s.evaluate(f"finetune/{method}/k{k}/{task}", tuned, demos, [k], [task])
                per_task[task] = done.stored_task(k, task)  # re-summarized below
                updates[task] = json.loads((out / "finetune.json").read_text())["updates"]
            per_k[str(k)] = {"per_task": per_task, "across_tasks": across_tasks(per_task), "updates": updates}
        results[method] = entry(ProtocolResult.from_json({"per_n": per_k}), frames)  # + the updates per task
    return results


EXPERIMENTS: dict[str, Callable[[Setting], dict[str, SuiteEntry]]] = {
    "few_shot": few_shot,
    "finetuning": finetuning,
    "n_train_tasks": n_train_tasks,
    "suboptimal": suboptimal,
    "domain_shift": domain_shift,
    "dropout": dropout,
    "no_demonstration": no_demonstration,
    "no_history": no_history,
    "state_only": state_only,
}
CONTINUOUS_ACTIONS_ONLY = (
    "n_train_tasks",
    "domain_shift",
    "suboptimal",
)  # continuous-action demonstrator variants


def check_experiment(name: str, s: Setting) -> None:
    """A clear error for an experiment that does not exist or does not apply to the setting's benchmark."""
    if name not in EXPERIMENTS:
        raise ValueError(f"unknown experiment {name!r}; use one of {sorted(EXPERIMENTS)}")
    if s.bench.discrete_actions and name in CONTINUOUS_ACTIONS_ONLY:
        raise ValueError(
            f"the {name} experiment is for a benchmark of continuous actions (its demonstrator variants), "
            f"not {s.benchmark}"
        )


def run_experiment(name: str, s: Setting) -> Path:
    """Run (or resume) one experiment; writes and returns ``<work>/results/<name>.json``."""
    check_experiment(name, s)
    result = SuiteResult.of_setting(s, name, EXPERIMENTS[name](s))
    path = result.write(s.work)
    if name == "few_shot":  # what the report draws of the DCRL checkpoint (t-SNE, attention)
        from lerobot_dcrl.experiments.analysis import analyse

        analyse(s, Path(result.entries["dcrl"].checkpoint))
    return path
