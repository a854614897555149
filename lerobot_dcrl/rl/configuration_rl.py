"""Configuration of the RL stage (``lerobot-dcrl-rl``): PPO over many training tasks, demonstrations as input.

Parsed by draccus like ``lerobot-train``'s: ``--policy.path=<lerobot-train checkpoint>/pretrained_model`` (a
``dcrl`` checkpoint, e.g. the imitation pipeline's) or ``--policy.type=dcrl`` (from scratch),
``--env.type=dcrl_metaworld --env.task=fold3-train --env.demo_root=<dataset>`` (the training tasks and the
dataset their demonstrations are drawn from), ``--ppo.*`` (supplementary Table 2's PPO, with the fine-tuning
recipe of docs/rl.md as its defaults: ``PPOConfig``) and the run's own fields.
"""

import datetime as dt
import logging
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import PreTrainedConfig, parser
from lerobot.configs.default import EvalConfig
from lerobot.envs.configs import EnvConfig

from lerobot_dcrl.checks import require_finite_numbers
from lerobot_dcrl.demos.dataset import demonstration_root
from lerobot_dcrl.demos.keys import MAX_DEMOS
from lerobot_dcrl.envs.configs import DcrlMazeEnvConfig, DcrlMetaworldEnvConfig
from lerobot_dcrl.hub import check_push
from lerobot_dcrl.lerobot_compat import TRACKER, TrackingConfig
from lerobot_dcrl.returns import DISCOUNT

RL_CONFIG_NAME = "rl_config.json"


@dataclass
class PPOConfig:
    """Supplementary Table 2, plus what the imitation pipeline adds. Names as in stable-baselines3's ``PPO`` (the
    PPO experts' settings use the same), so one vocabulary serves both.

    The defaults fine-tune a BC checkpoint without losing it: the measured recipe of docs/rl.md (round 2 of the
    equal-CPU comparison, chosen on fold 1's training tasks; the ``cpu`` scale's RL stage): two value-only
    updates, the actor's rate warmed up over 8 updates to 1e-5 (the critic's 1e-4), the BC term at a constant
    weight 2, the log std reset to -2, an early stop at a KL of 1.5 x 0.02. Table 2's PPO as the paper ran it
    (from scratch) is ``TABLE_2_FLAGS``; each field's comment gives its Table 2 value."""

    # PPO's clipping epsilon (Table 2: 0.2).
    clip_range: float = 0.2
    # Discount factor (Table 2: 0.99).
    gamma: float = DISCOUNT
    # GAE lambda (Table 2: 0.95).
    gae_lambda: float = 0.95
    # Passes over an update's frames (Table 2: 6).
    n_epochs: int = 6
    # AdamW learning rate, the critic's (the value head's) and, unless actor_learning_rate says otherwise, the
    # actor's (Table 2: 3e-4).
    learning_rate: float = 1e-4
    # Anneal the learning rate linearly to 0 over the run's total_frames (Table 2: yes).
    anneal_lr: bool = True
    # Entropy bonus coefficient (Table 2: 1e-3).
    ent_coef: float = 1e-3
    # Value loss coefficient (Table 2: 0.5).
    vf_coef: float = 0.5
    # AdamW's L2 regularization (Table 2: 1e-4).
    weight_decay: float = 1e-4
    # The paper's 1024 update time-steps, per sub-env: a round runs one whole episode per sub-env, so an update
    # takes rounds until n_steps * n_envs frames are reached (a little more).
    n_steps: int = 1024
    # Steps per minibatch (Table 2: 256); minibatches hold whole episodes (the causal history needs every
    # earlier step), round(frames / batch_size) of them per epoch, balanced by steps.
    batch_size: int = 256
    # Gradient-norm clipping (Table 2: 0.5).
    max_grad_norm: float = 0.5
    # Stop an update's epochs at the first minibatch whose approximate KL from the rollout's policy exceeds
    # 1.5 x target_kl (stable-baselines3's PPO; None: all n_epochs, the paper's). A fine-tuned BC policy can
    # need it: on Meta-World fold 1 at the cpu scale the first policy update moved it by a KL of 0.59 and its
    # training-task success fell by a third (docs/results.md).
    # --ppo.target_kl=null: no early stop (Table 2).
    target_kl: float | None = 0.02
    # Standardize the advantages over each update's steps (stable-baselines3 does it per minibatch; ours hold
    # a few whole episodes, often one, and standardizing within one episode would erase how well it went).
    normalize_advantage: bool = True
    # Weight of a behaviour-cloning term on bc_batch_size frames of the demonstration dataset (Table 2: 0).
    bc_coef: float = 2.0
    # The BC term's weight is bc_coef * bc_coef_decay ** k at the k-th update after the value-only phase (DAPG's
    # decaying imitation term; 1: constant).
    bc_coef_decay: float = 1.0
    # Updates after the value-only phase over which the actor's learning rate rises linearly from
    # learning_rate / actor_warmup_updates to learning_rate (PIRLNav's warm-up; 0: at once). The value head
    # always gets the full rate (Table 2: 0).
    actor_warmup_updates: int = 8
    # The actor's own learning rate (every weight but the value head's), annealed and warmed up as learning_rate
    # is; None: learning_rate. The critic (the value head) keeps learning_rate. A precise BC policy wants a small
    # one (PIRLNav gives the actor a rate ~15 times below the critic's): Adam moves every weight by about its
    # rate at each step, whatever the gradient (docs/rl.md). --ppo.actor_learning_rate=null: learning_rate
    # (Table 2).
    actor_learning_rate: float | None = 1e-5
    # False: the value loss trains the value head alone and leaves the trunk it shares with the policy (the
    # encoder and decoder) to the policy's loss, so fitting the critic cannot move the actions.
    value_trunk_gradients: bool = True
    # Frames of the behaviour-cloning term per minibatch.
    bc_batch_size: int = 32
    # First updates that train the value head alone: use it when starting from a BC checkpoint, whose critic is
    # untrained, so that random advantages do not move a good policy (Table 2: 0).
    value_warmup_updates: int = 2
    # Reset the Gaussian policy's log standard deviation at the start of a run (a BC checkpoint never trained it;
    # the mazes' discrete actions have none). --ppo.initial_log_std=null keeps the policy's (Table 2).
    initial_log_std: float | None = -2.0
    # Scale the rewards the losses see by the running standard deviation of the discounted return
    # (stable-baselines3's VecNormalize; the paper does not say). The env's rewards and the logged returns keep
    # the env's units. The mazes need it: their +100 goal and -20 a step near walls otherwise reach a critic
    # that shares its trunk with the policy unscaled.
    normalize_rewards: bool = False

    def __post_init__(self):
        require_finite_numbers(self, "ppo.")
        for name in ("n_epochs", "n_steps", "batch_size", "bc_batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"ppo.{name} must be >= 1, got {getattr(self, name)}")
        for name in (
            "clip_range",
            "learning_rate",
            "bc_coef",
            "value_warmup_updates",
            "actor_warmup_updates",
        ):
            if getattr(self, name) < 0:
                raise ValueError(f"ppo.{name} must be >= 0, got {getattr(self, name)}")
        if self.actor_learning_rate is not None and self.actor_learning_rate < 0:
            raise ValueError(
                f"ppo.actor_learning_rate must be >= 0 (or None: learning_rate), got {self.actor_learning_rate}"
            )
        if self.target_kl is not None and self.target_kl <= 0:
            raise ValueError(f"ppo.target_kl must be > 0 (or None: no early stop), got {self.target_kl}")
        if not 0 < self.bc_coef_decay <= 1:
            raise ValueError(f"ppo.bc_coef_decay must be in (0, 1], got {self.bc_coef_decay}")
        for name in ("gamma", "gae_lambda"):  # discounts: 1.5 would make returns grow without bound (NaN)
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"ppo.{name} must be between 0 and 1, got {getattr(self, name)}")
        if self.clip_range > 1:
            raise ValueError(
                f"ppo.clip_range is a ratio bound, at most 1 (Table 2: 0.2), got {self.clip_range}"
            )
        for name in ("ent_coef", "vf_coef", "weight_decay", "max_grad_norm"):
            if getattr(self, name) < 0:
                raise ValueError(f"ppo.{name} must be >= 0, got {getattr(self, name)}")


# Supplementary Table 2's PPO as the paper ran it, from where the defaults above differ (the fields added for
# fine-tuning off): what an RL checkpoint written before a field existed was trained with (stages.checkpoint_ppo),
# and the flags that give the paper's PPO from lerobot-dcrl-rl (docs/rl.md).
TABLE_2 = {
    "learning_rate": 3e-4,
    "actor_learning_rate": None,
    "value_warmup_updates": 0,
    "actor_warmup_updates": 0,
    "bc_coef": 0.0,
    "bc_coef_decay": 1.0,
    "target_kl": None,
    "initial_log_std": None,
}


def ppo_flags(settings: dict) -> list[str]:
    """``--ppo.<name>=<value>`` for each setting (None as draccus spells it: ``null``)."""
    return [f"--ppo.{name}={'null' if value is None else value}" for name, value in settings.items()]


TABLE_2_FLAGS = ppo_flags(TABLE_2)


@dataclass
class RLTrainConfig:
    """``max_demos``: collections of n ~ Uniform{1..max_demos} demonstrations per episode (``fixed_n_demos``:
    always max_demos); unset, the policy's own ``max_demos`` (0 for the no-demonstration policy), and never
    more than the policy takes. ``total_frames``: the run's budget.
    ``eval_task``: held-out tasks (e.g. ``fold3``) evaluated every ``env_eval_freq`` updates and at the end through
    LeRobot's own eval loop, with ``eval_n_demos`` demonstrations from ``--env.demo_root``. A checkpoint
    (``checkpoints/last``) is written after every update; every ``save_freq``-th is kept.
    ``--resume=true`` continues from the newest checkpoint in ``--output_dir``.

    ``n_envs`` sub-envs run one episode each per rollout round and the policy acts for all of them in one
    batched call per step; ``n_workers`` processes step them (None: one per sub-env), each its consecutive
    share. On a few cores, more sub-envs than workers (e.g. ``--n_envs=16 --n_workers=2`` on 2 cores) keeps
    the simulators busy: the policy's per-step cost is mostly fixed. The episodes do not depend on
    ``n_workers``. ``n_envs`` also sets the update's size (``ppo.n_steps * n_envs`` frames)."""

    # The training tasks' env (--env.type=dcrl_metaworld or dcrl_maze, --env.task, --env.demo_root).
    env: EnvConfig
    # The policy to train: --policy.path=<checkpoint> (e.g. lerobot-train's) or --policy.type=dcrl (from scratch).
    policy: PreTrainedConfig | None = None
    ppo: PPOConfig = field(default_factory=PPOConfig)
    # Evaluation of --eval_task through LeRobot's eval loop (episodes, parallel envs).
    eval: EvalConfig = field(default_factory=lambda: EvalConfig(n_episodes=10, batch_size=5))
    # Sub-envs, one episode each per rollout round; also the update's size (ppo.n_steps * n_envs frames).
    n_envs: int = 4
    # Processes stepping the sub-envs, each its consecutive share (None: one per sub-env).
    n_workers: int | None = None
    # Step the sub-envs in worker processes (False: in this process).
    use_async_envs: bool = True
    # Most demonstrations in an episode's collection (n ~ Uniform{1..max_demos}); None: the policy's own
    # max_demos (0 for the no-demonstration policy); never more than the policy takes.
    max_demos: int | None = None
    # Every collection holds exactly max_demos demonstrations.
    fixed_n_demos: bool = False
    # The run's budget of environment frames.
    total_frames: int = 200_000
    # Held-out tasks (e.g. fold3) evaluated every env_eval_freq updates and at the end (None: no evaluation).
    eval_task: str | None = None
    # Demonstrations per collection in that evaluation (from --env.demo_root).
    eval_n_demos: int = 1
    # Updates between evaluations, and at the end (0: none).
    env_eval_freq: int = 10
    # Every save_freq-th update's checkpoint is kept (checkpoints/last is written after every update).
    save_freq: int = 10
    # Where checkpoints, metrics.jsonl and the run lock go.
    output_dir: Path | None = None
    job_name: str | None = None
    # Continue from the newest checkpoint in --output_dir.
    resume: bool = False
    # Seeds: training episodes use seed + 1,000,000 + i (apart from lerobot-eval's seed + i).
    seed: int = 1000
    # Experiment tracking, as lerobot-train's and through LeRobot's own logger: with LeRobot 0.7 Trackio
    # (--trackio.enable=true; --trackio.push_to_hub=false keeps it in the local database), with 0.6.1 Weights &
    # Biases (--wandb.enable=true). The run's config and every metrics.jsonl row, with the frame count as step;
    # a resumed run continues the same run. Off by default here (lerobot-train 0.7 has Trackio on).
    if TRACKER == "trackio":
        trackio: TrackingConfig = field(default_factory=lambda: TrackingConfig(enable=False))
    else:
        wandb: TrackingConfig = field(default_factory=TrackingConfig)

    # What LeRobot's loggers read of a training config besides the fields above.
    dataset = None  # the RL stage has no training dataset of its own (demonstrations come with --env)
    is_reward_model_training = False

    @property
    def trainable_config(self) -> PreTrainedConfig | None:
        return self.policy

    def to_dict(self) -> dict:
        import draccus

        return draccus.encode(self)

    def __post_init__(self) -> None:
        policy_path = parser.get_path_arg("policy")
        if policy_path:
            cli_overrides = parser.get_cli_overrides("policy") or []
            self.policy = PreTrainedConfig.from_pretrained(policy_path, cli_overrides=cli_overrides)
            self.policy.pretrained_path = Path(policy_path)
        self.validate()
        if not self.job_name:
            self.job_name = f"dcrl_rl_{self.env.type}"
        if self.output_dir is None:
            now = dt.datetime.now()
            self.output_dir = Path("outputs/rl") / f"{now:%Y-%m-%d}/{now:%H-%M-%S}_{self.job_name}"
            logging.info(f"no --output_dir given, writing to {self.output_dir}")
        if self.resume and not Path(self.output_dir).is_dir():  # before anything (the run lock) creates it
            raise FileNotFoundError(
                f"--resume=true but there is nothing to resume: --output_dir={self.output_dir} does not exist "
                "(start a new run without --resume, or name the directory of the run to continue)"
            )

    def validate(self) -> None:
        """Clear errors for a run that cannot work, before any env or worker starts."""
        require_finite_numbers(self)
        if not isinstance(self.env, DcrlMetaworldEnvConfig | DcrlMazeEnvConfig):
            raise ValueError(
                f"the RL stage runs on this plugin's env types (dcrl_metaworld, dcrl_maze), got {self.env.type!r}"
            )
        if self.policy is None and not self.resume:
            raise ValueError("give a policy: --policy.path=<dcrl checkpoint> or --policy.type=dcrl")
        if self.policy is not None and self.policy.type != "dcrl":
            raise ValueError(
                f"the RL stage trains a dcrl policy; {self.policy.pretrained_path or '--policy.type'} is a "
                f"{self.policy.type!r} policy"
            )
        self._check_max_demos()
        if self.policy is not None:
            check_push(self.policy.push_to_hub, self.policy.repo_id)
        if not self.env.demo_root:  # collections (and, from scratch, the state statistics) come from it
            self.env.demo_root = str(demonstration_root(self.env.demo_repo_id, None))
        if self.n_envs < 1 or self.total_frames < 1:
            raise ValueError(f"n_envs and total_frames must be >= 1, got {self.n_envs}, {self.total_frames}")
        if self.n_workers is not None and not 1 <= self.n_workers <= self.n_envs:
            raise ValueError(f"n_workers must be between 1 and n_envs={self.n_envs}, got {self.n_workers}")

    @classmethod
    def __get_path_fields__(cls) -> list[str]:
        return ["policy"]

    def _check_max_demos(self) -> None:
        """``max_demos`` unset: the policy's. Set: within 0..MAX_DEMOS and not above what the policy takes. A
        resumed run learns its policy in ``prepare_run``, which checks again."""
        if self.policy is None:
            return
        takes = self.policy.max_demos
        if self.max_demos is None:
            self.max_demos = takes
        if not 0 <= self.max_demos <= MAX_DEMOS:
            raise ValueError(f"max_demos must be between 0 and {MAX_DEMOS}, got {self.max_demos}")
        if self.max_demos > takes:
            raise ValueError(
                f"--max_demos={self.max_demos} draws collections of up to {self.max_demos} demonstrations, but the "
                f"policy takes at most {takes} (its max_demos); leave --max_demos unset to use the policy's"
            )
