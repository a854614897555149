"""The three scales every experiment runs at: budgets of each stage, task counts and the swept values.

- ``smoke``: minutes on 2 cores, what the tests run; numbers mean nothing, they show the pipeline works
  (episodes are cut to 30 steps, two training and two test tasks, a few updates of each stage).
- ``cpu``: a few hours on 2 cores per experiment and split (reduced budgets, documented here and in the
  report); every stage caches and resumes, so a run can be spread over several sittings. Each stage spends
  about the wall time of the earlier, slower code on a larger budget: BC samples are whole demonstrations
  decoded 4 to an encoded collection, so 1,200 steps take about the wall time 800 of the earlier prefix
  sample's took (the speed-ups and their dates: ``benchmarks/``, docs/benchmarks.md):

  ==========  =====================================  ==================  ========================
  stage       cpu budget                             paper's             fraction of the paper's
  ==========  =====================================  ==================  ========================
  export      100 PPO-expert episodes per task       200 per task        (demos_matter needs 100)
  BC          1,200 steps x 256 = 307,200 samples    100k x 256 (ours)   1.2%
  RL          1.6 M frames, 16 sub-envs, 2 workers   250 M frames        0.64%
  REPTILE     60 x 25 x 32 = 48,000 samples          1000 x 250 x 256    0.075%
  ==========  =====================================  ==================  ========================

  The paper's BC step count is our assumption (``ASSUMED_PAPER_BC_STEPS``): Table 3 gives the batch size
  (256) and early stopping, not a number of steps.
- ``paper``: the paper's budgets (about 250 million RL frames per benchmark with 45-50 training
  environments, Table 2-4 settings (the RL stage's from the DCBC+MT checkpoint with 2 value-only updates and
  the early stop at a KL of 1.5 x 0.02), 300 evaluation episodes); for a GPU machine (``--device``), not run here.

The values a sweep leaves out at a scale are taken from the few-shot experiment (sigma 0, all training
tasks, no dropout, the normal demonstrator), so a figure always has its reference point.
"""

from dataclasses import dataclass

from lerobot_dcrl.experiments.stages import BCBudget, EvalBudget, ReptileBudget, RLBudget

# The paper's behaviour-cloning steps as WE assume them (Table 3 gives batch 256 and early stopping, no step
# count): the paper scale's budget and the denominator of every "fraction of the paper's BC samples".
ASSUMED_PAPER_BC_STEPS = 100_000


@dataclass(frozen=True)
class Scale:
    name: str
    train_tasks: int | None  # how many of the split's training tasks (None: all)
    test_tasks: int | None  # how many of its test tasks (None: all)
    episodes: int  # demonstrations exported per task
    bc: BCBudget
    rl: RLBudget
    reptile: ReptileBudget
    evaluation: EvalBudget
    n_demos: tuple[int, ...]  # demonstrations per collection at test time
    finetune_ks: tuple[int, ...]  # demonstrations of the test task fine-tuned on
    finetune_max_steps: int
    sigmas: tuple[float, ...]  # demonstrator noise (0 is the few-shot experiment's)
    train_task_counts: tuple[int, ...]  # Meta-World training tasks (all is the few-shot experiment's)
    dropouts: tuple[float, ...]  # fraction of demonstration steps removed at test time (0 is few-shot's)
    action_scale: float = 0.5  # the domain-shifted demonstrator (see datasets_build.experts)
    action_delay: int = 3
    episode_length: int | None = None  # RL and evaluation episodes (None: the benchmark's, 500 / 300 steps)
    finetune_methods: tuple[str, ...] = ("dcrl", "dcbc_mt", "dcbc_reptile")  # few-shot methods fine-tuned
    condition_episodes: int = 200  # demos_matter: episodes per (checkpoint, split, condition, n), at least

    @property
    def env_options(self) -> tuple[str, ...]:
        return () if self.episode_length is None else (f"--env.episode_length={self.episode_length}",)


SCALES = {
    # two test tasks, of two families: the unrelated-task control (few_shot_heldout) needs another family
    "smoke": Scale(
        name="smoke", train_tasks=2, test_tasks=2, episodes=3,
        bc=BCBudget(steps=4, batch_size=4, save_freq=4),
        rl=RLBudget(frames=64, n_envs=2, n_steps=32, learning_rate=1e-4, value_warmup_updates=0, async_envs=False),
        reptile=ReptileBudget(outer_updates=2, inner_updates=2, batch_size=4, save_every=2),
        evaluation=EvalBudget(episodes=2, batch_size=2),
        n_demos=(1, 2), finetune_ks=(1,), finetune_max_steps=3,
        sigmas=(1.0,), train_task_counts=(1,), dropouts=(0.66,), episode_length=30, condition_episodes=2,
    ),
    "cpu": Scale(
        name="cpu", train_tasks=None, test_tasks=None, episodes=100,
        bc=BCBudget(steps=1200, batch_size=256, save_freq=100),  # a stopped session keeps most of its steps
        # the RL recipe of the issue "An RL stage that improves what it starts from" (docs/rl.md): round 2 of the
        # equal-CPU comparison (results/rl_vs_bc_r2.md), chosen over round 1's on fold 1's training tasks: the
        # actor's warm-up at its own rate 1e-5 (the critic's 1e-4), the BC term at a constant weight 2, the
        # early stop at a KL of 1.5 x 0.02 (stable-baselines3's; without it, fold 1's first policy update moved the
        # BC policy by a KL of 0.59 and its training-task success fell from 54% to 35%: docs/results.md; on both
        # benchmarks since 2026-12-24, the whole recipe on both; a maze update has not reached it yet, docs/rl.md), the
        # benchmark's rl_options (Meta-World: log std -2); 1.6 M frames. Its stages and cells are train/dcrl_r2,
        # eval/.../dcrl_r2 (round 1's keep their plain names: Setting.rl_recipe_name)
        rl=RLBudget(frames=1_600_000, n_envs=16, n_steps=1024, learning_rate=1e-4, value_warmup_updates=2, n_workers=2,
                    actor_warmup_updates=8, bc_coef=2.0, bc_coef_decay=1.0, actor_learning_rate=1e-5, target_kl=0.02,
                    recipe="r2"),
        reptile=ReptileBudget(outer_updates=60, inner_updates=25, batch_size=32, save_every=10),
        evaluation=EvalBudget(episodes=10, batch_size=5),
        n_demos=(1, 2, 3, 4, 5), finetune_ks=(1, 5), finetune_max_steps=100, finetune_methods=("dcrl",),
        sigmas=(0.5, 1.0), train_task_counts=(10, 20, 40), dropouts=(0.33, 0.66),
    ),
    "paper": Scale(
        name="paper", train_tasks=None, test_tasks=None, episodes=200,
        bc=BCBudget(steps=ASSUMED_PAPER_BC_STEPS, batch_size=256, save_freq=10_000, early_stopping_share=0.1),
        rl=RLBudget(frames=250_000_000, n_envs=48, n_steps=1024, learning_rate=3e-4, value_warmup_updates=2,
                    target_kl=0.02),
        reptile=ReptileBudget(outer_updates=1000, inner_updates=250, batch_size=256, save_every=50, early_stopping_share=0.1),
        evaluation=EvalBudget(episodes=300, batch_size=10),
        n_demos=(1, 2, 3, 4, 5), finetune_ks=(1, 2, 3, 4, 5), finetune_max_steps=10_000,
        sigmas=(0.1, 0.2, 0.5, 1.0), train_task_counts=(10, 20, 40), dropouts=(0.33, 0.66), condition_episodes=300,
    ),
}  # fmt: skip


def get_scale(name: str) -> Scale:
    if name not in SCALES:
        raise ValueError(f"unknown scale {name!r}; use one of {sorted(SCALES)}")
    return SCALES[name]
