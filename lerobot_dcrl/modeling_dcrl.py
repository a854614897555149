"""The ``dcrl`` policy: LeRobot batches <-> the demonstration-conditioned network.

Training (``lerobot-train``): LeRobot hands the policy single frames. The policy builds a demonstration bank
from the training dataset it is given (``dataset_meta``), and for every frame takes the frame's whole episode
as a history and draws a collection of other demonstrations of its task, shared by up to
``histories_per_collection`` histories of the task (``lerobot_dcrl.demos.training``); the loss is the
paper's behaviour-cloning loss (squared error, or cross-entropy for discrete actions) at every history step.

Evaluation (``lerobot-eval``): demonstrations arrive with the observation (``observation.demos``,
``observation.demo_lengths``, from the env). ``reset()`` starts an episode; the first ``select_action`` of
an episode encodes the demonstrations once, and every call extends the history decoder's key/value cache
by one step.

RL (``lerobot_dcrl.rl``): rollouts call ``start_episodes`` and ``sample_action`` (the same encoding and
history cache as evaluation); updates call ``evaluate_actions`` (log-probabilities, entropies and values of
whole episodes, with gradients) and, for the optional imitation term, ``behaviour_cloning_loss``.

Every training computation (behaviour cloning, fine-tuning, REPTILE, PPO updates) takes a packed
``TrainingBatch`` (only real steps) and runs in the configured ``batch_layout``: ``packed`` (real steps only,
``lerobot_dcrl.network.ragged``) or ``padded`` (the reference).
"""

from typing import Any

import numpy as np
import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from lerobot_dcrl.behaviour_cloning import DcrlInputs, behaviour_cloning_loss, sample_actions, sample_features
from lerobot_dcrl.checks import readable_weights
from lerobot_dcrl.configuration_dcrl import DcrlConfig
from lerobot_dcrl.demos.dataset import DemonstrationBank, demo_content, policy_inputs, read_provenance
from lerobot_dcrl.demos.keys import OBS_DEMO_LENGTHS, OBS_DEMOS
from lerobot_dcrl.demos.training import TrainingBatch, check_trainable, sample_training_batch
from lerobot_dcrl.network.dcrl_network import DcrlNetwork, DcrlNetworkConfig
from lerobot_dcrl.network.decoder import DemonstrationMemory, HistoryCache


def check_demo_lengths(lengths: Tensor, max_len: int | None) -> None:
    """Demonstration lengths must be whole numbers of steps in 0..T (0: an unused slot)."""
    if lengths.is_floating_point() and not torch.equal(lengths, lengths.round()):
        raise ValueError(
            f"{OBS_DEMO_LENGTHS} must be whole numbers of steps, got {lengths.flatten()[:8].tolist()}"
        )
    if (lengths < 0).any():
        raise ValueError(f"{OBS_DEMO_LENGTHS} must be >= 0, got {lengths.min().item()}")
    if max_len is not None and (lengths > max_len).any():
        raise ValueError(
            f"{OBS_DEMO_LENGTHS} of up to {lengths.max().item()} steps, but the demonstrations hold {max_len}"
        )


def read_dataset_inputs(config: DcrlConfig, dataset_meta: Any) -> None:
    """What the training dataset tells the config (its provenance's ``policy_inputs`` and ``demo_content``, or for
    a dataset of another exporter, its features): the demonstrations' content, the action's kind and size, the
    paper's state dims, the longest demonstration (checked against ``demo_max_len``)."""
    config.demo_content = demo_content(dataset_meta.root)
    config.dataset_benchmark = read_provenance(dataset_meta.root).get("benchmark")
    inputs = policy_inputs(dataset_meta.root)
    config.discrete_actions = dataset_meta.features[ACTION]["dtype"].startswith("int")
    if inputs is None:
        config.resolve_state_indices(config.robot_state_feature.shape[0])
        return
    (state_dim,) = dataset_meta.features[OBS_STATE]["shape"]
    if inputs.state_dim != state_dim or inputs.discrete_actions != config.discrete_actions:
        raise ValueError(
            f"{dataset_meta.root}: its provenance describes {inputs.state_dim}-dim states and "
            f"{'discrete' if inputs.discrete_actions else 'continuous'} actions, its features do not"
        )
    if inputs.discrete_actions:
        config.n_discrete_actions = inputs.action_size
    if inputs.demo_max_len > config.demo_max_len:
        raise ValueError(
            f"{dataset_meta.root}: demonstrations of up to {inputs.demo_max_len} steps, but demo_max_len is "
            f"{config.demo_max_len}: pass --policy.demo_max_len={inputs.demo_max_len}"
        )
    config.resolve_state_indices(state_dim, inputs.paper_state_indices)


class DcrlPolicy(PreTrainedPolicy):
    config_class = DcrlConfig
    name = "dcrl"

    def __init__(
        self, config: DcrlConfig, dataset_stats: dict | None = None, dataset_meta: Any = None, **kwargs
    ):
        super().__init__(config)
        if dataset_meta is not None:  # training: the dataset says what demonstrations and actions are
            read_dataset_inputs(config, dataset_meta)
        config.validate_features()
        self.config = config
        (self.state_dim,) = config.robot_state_feature.shape
        self.action_dim = 1 if config.discrete_actions else config.action_feature.shape[0]
        self.bank: DemonstrationBank | None = None
        if dataset_meta is not None:
            self.bank = DemonstrationBank.from_dataset(dataset_meta.repo_id, dataset_meta.root)
            check_trainable(self.bank)
        self.inputs = DcrlInputs(
            self.state_dim, self._state_indices(), self.action_dim, config.discrete_actions,
            config.n_discrete_actions, config.demo_content, config.min_state_std, config.state_features,
        )  # fmt: skip
        if dataset_stats is not None and OBS_STATE in dataset_stats:
            self.inputs.set_state_statistics(
                dataset_stats[OBS_STATE]["mean"], dataset_stats[OBS_STATE]["std"]
            )
        self.network = DcrlNetwork(
            DcrlNetworkConfig(
                demo_dim=self.inputs.demo_dim,
                observation_dim=self.inputs.observation_dim,
                action_dim=config.n_discrete_actions if config.discrete_actions else self.action_dim,
                discrete_actions=config.discrete_actions,
                history_window=config.history_window,
                **config.architecture(),
            )
        )
        self._rng = np.random.default_rng(torch.initial_seed())
        self.reset()

    # -- inputs -----------------------------------------------------------------------------------------
    def _state_indices(self) -> list[int]:
        return self.config.resolve_state_indices(self.state_dim)

    @property
    def state_mean(self) -> Tensor:
        return self.inputs.state_mean

    @property
    def state_std(self) -> Tensor:
        return self.inputs.state_std

    @property
    def raw_demo_dim(self) -> int:
        """Per-step size of the demonstrations the policy takes in (full state, plus action)."""
        return self.inputs.raw_demo_dim

    def prepare_states(self, states: Tensor) -> Tensor:
        return self.inputs.prepare_states(states)

    def prepare_demos(self, demos: Tensor, lengths: Tensor) -> Tensor:
        return self.inputs.prepare_demos(demos, lengths)

    def check_demos(self, demos: Tensor, lengths: Tensor) -> None:
        """Clear errors for demonstrations the policy cannot take."""
        if demos.ndim != 4 or demos.shape[-1] != self.raw_demo_dim:
            raise ValueError(
                f"{OBS_DEMOS} must be (batch, n, T, {self.raw_demo_dim}) for {self.config.demo_content} "
                f"demonstrations of {self.state_dim}-dim states; got {tuple(demos.shape)}"
            )
        if demos.shape[1] > self.config.max_demos:
            raise ValueError(
                f"got {demos.shape[1]} demonstrations, more than max_demos={self.config.max_demos}"
            )
        if lengths.shape != demos.shape[:2]:
            raise ValueError(
                f"{OBS_DEMO_LENGTHS} must be {tuple(demos.shape[:2])}, got {tuple(lengths.shape)}"
            )
        if not torch.isfinite(demos).all():
            raise ValueError(f"{OBS_DEMOS} contains NaN or inf")
        check_demo_lengths(lengths, demos.shape[2])

    def check_sample(self, sample: TrainingBatch) -> None:
        """Clear errors for a packed training sample the policy cannot take."""
        if len(sample.demo_steps) and sample.demo_steps.shape[-1] != self.raw_demo_dim:
            raise ValueError(
                f"demonstration steps have {sample.demo_steps.shape[-1]} features, expected {self.raw_demo_dim} "
                f"({self.config.demo_content} demonstrations of {self.state_dim}-dim states)"
            )
        check_demo_lengths(torch.from_numpy(sample.demo_lengths), None)
        collections = sample.collection_of_history
        if len(collections) != sample.size or (
            sample.size and not 0 <= collections.min() <= collections.max() < len(sample.demo_lengths)
        ):
            raise ValueError(
                f"each of the {sample.size} histories must read one of the {len(sample.demo_lengths)} collections"
            )
        if int(sample.demo_lengths.sum()) != len(sample.demo_steps):
            raise ValueError(
                f"the demonstration lengths sum to {int(sample.demo_lengths.sum())}, but there are "
                f"{len(sample.demo_steps)} demonstration steps"
            )
        n_demos = int((sample.demo_lengths > 0).sum(1).max(initial=0))
        if n_demos > self.config.max_demos:
            raise ValueError(f"got {n_demos} demonstrations, more than max_demos={self.config.max_demos}")
        if len(sample.history_lengths) == 0 or (sample.history_lengths < 1).any():
            raise ValueError("every history needs at least one step")
        if not np.isfinite(sample.demo_steps).all():
            raise ValueError("the demonstrations contain NaN or inf")

    def check_states(self, states: Tensor) -> None:
        if states.shape[-1] != self.state_dim:
            raise ValueError(f"{OBS_STATE} has {states.shape[-1]} dims, expected {self.state_dim}")
        if not torch.isfinite(states).all():
            raise ValueError(f"{OBS_STATE} contains NaN or inf")

    def _demos_of(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """The batch's demonstrations; an empty collection if the env sent one (``--env.n_demos=0``) or if the
        policy takes none. A policy that takes demonstrations refuses a batch with no demonstration key."""
        states = batch[OBS_STATE]
        empty = (
            states.new_zeros(states.shape[0], 0, 0, self.raw_demo_dim),
            states.new_zeros(states.shape[0], 0),
        )
        if OBS_DEMO_LENGTHS not in batch:
            if self.config.max_demos > 0:
                raise ValueError(
                    f"this dcrl policy takes demonstrations (max_demos={self.config.max_demos}), but the observation "
                    f"has no {OBS_DEMO_LENGTHS}: pass --env.n_demos=N with --env.demo_root, or --env.n_demos=0 to "
                    "evaluate it with none on purpose"
                )
            return empty
        lengths = batch[OBS_DEMO_LENGTHS]
        check_demo_lengths(lengths, None)  # before rounding to integers hides a fraction
        if OBS_DEMOS not in batch:
            if lengths.any():
                raise ValueError(f"{OBS_DEMO_LENGTHS} has non-zero lengths but the batch has no {OBS_DEMOS}")
            return empty  # the explicit empty collection of --env.n_demos=0
        return batch[OBS_DEMOS], lengths.long()

    # -- LeRobot policy API -----------------------------------------------------------------------------
    @classmethod
    def _load_as_safetensor(cls, model, model_file: str, map_location: str, strict: bool):
        """LeRobot's loading, with a damaged or incomplete weights file named in a one-line error."""
        with readable_weights(model_file):
            return super()._load_as_safetensor(model, model_file, map_location, strict)

    def get_optim_params(self) -> dict:
        return self.parameters()

    def reset(self) -> None:
        """Start new episodes: the next ``select_action`` encodes their demonstrations."""
        self._memory: DemonstrationMemory | None = None
        self._history_cache: HistoryCache | None = None

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        if self._memory is None:
            self.start_episodes(*self._demos_of(batch))
        features = self._next_step_features(batch[OBS_STATE])
        if self.config.action_selection == "sample":
            action = self.network.action_head.distribution(features).sample()
        else:
            action = self.network.action_head.mode(features)
        return action.unsqueeze(-1).float() if self.config.discrete_actions else action

    def generate_model_card(self, dataset_repo_id, model_type, license, tags, cfg=None, dataset_meta=None):
        """The plugin's card (``lerobot_dcrl.reporting.model_card``) in place of LeRobot's generic one: what the policy
        takes, how to evaluate it with demonstrations, its training data and budget, the BibTeX."""
        from lerobot_dcrl.reporting.model_card import model_card

        budget = (
            f"{cfg.steps:,} steps at batch {cfg.batch_size}" if cfg is not None else "budget not recorded"
        )
        training = f"Behaviour cloning (DCBC+MT) with `lerobot-train --policy.type=dcrl`: {budget}."
        return model_card(self.config, dataset_repo_id, training, self.config.repo_id)

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The current step's action as a chunk of one (advances the episode's history like select_action)."""
        return self.select_action(batch).unsqueeze(1)

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Behaviour-cloning loss of frames of the training dataset (see module docstring)."""
        if self.bank is None:
            raise RuntimeError(
                "dcrl training needs its dataset: build the policy with dataset_meta (lerobot-train does)"
            )
        per_sample, info = self.behaviour_cloning_loss(self._training_sample(batch))
        loss = per_sample.mean() if reduction == "mean" else per_sample
        return loss, info

    def sample_features(self, sample: TrainingBatch) -> Tensor:
        """Decoder features (N_h, H) of every history step of a packed sample, in (sample, time) order, with
        gradients; computed in the configured ``batch_layout`` (both give the same features)."""
        self.check_sample(sample)
        return sample_features(self.network, self.inputs, sample, self.config.batch_layout)

    def behaviour_cloning_loss(self, sample: TrainingBatch) -> tuple[Tensor, dict]:
        """Per-sample loss (B,) of a training sample (collections, histories and the demonstrator's actions),
        averaged over every step of each history; also used as the RL stage's optional imitation term."""
        self.check_sample(sample)
        per_sample = behaviour_cloning_loss(self.network, self.inputs, sample, self.config.batch_layout)
        info = {
            "bc_loss": per_sample.mean().item(),
            "n_demos": float((sample.demo_lengths > 0).sum(1).mean()),
            "history_len": float(sample.history_lengths.mean()),
        }
        return per_sample, info

    def _training_sample(self, batch: dict[str, Tensor]) -> TrainingBatch:
        """Collections and own-episode histories for the batch's frames, drawn from the bank."""
        episode_index = batch["episode_index"].cpu().numpy().astype(np.int64)
        rows = self.bank.rows_of_episodes(episode_index)
        frame_index = batch["index"].cpu().numpy().astype(np.int64) - self.bank.first_index[rows]
        return self.training_sample(self.bank, episode_index, frame_index, self._rng)

    def training_sample(
        self, bank: DemonstrationBank, episode_index: np.ndarray, frame_index: np.ndarray, rng
    ) -> TrainingBatch:
        """The behaviour-cloning sample of frames (``episode_index``, ``frame_index``) of ``bank`` as this
        policy's config draws it (``bc_history``, ``histories_per_collection``, ``max_demos``): what
        ``lerobot-train``, the RL stage's imitation term, REPTILE and early stopping train or validate on."""
        return sample_training_batch(
            bank, episode_index, self.config.max_demos, rng, self.config.histories_per_collection,
            frame_index if self.config.bc_history == "prefix" else None,
        )  # fmt: skip

    # -- RL (lerobot_dcrl.rl) ---------------------------------------------------------------------------
    def start_episodes(self, demos: Tensor, demo_lengths: Tensor) -> None:
        """Begin a batch of episodes: encode their collections (B, n, T, raw_demo_dim) once, empty history."""
        self.check_demos(demos, demo_lengths)
        self._memory = self.network.encode(self.prepare_demos(demos, demo_lengths), demo_lengths)
        self._history_cache = None

    def keep_episodes(self, keep: Tensor) -> None:
        """Go on with the episodes ``keep`` (a (B,) mask over the current batch) only: RL rollouts drop the
        episodes that ended, so the policy computes for running ones alone."""
        memory, cache = self._memory, self._history_cache
        self._memory = DemonstrationMemory(
            [(k[keep], v[keep]) for k, v in memory.keys_values], memory.valid[keep]
        )
        if cache is not None:
            self._history_cache = HistoryCache(
                cache.positions,
                [(k[keep], v[keep]) for k, v in cache.keys_values],
                None if cache.recent is None else cache.recent[keep],
            )

    def _next_step_features(self, states: Tensor) -> Tensor:
        """Decoder features (B, H) of the episodes' next states (B, state_dim), extending the cached history."""
        self.check_states(states)
        if self._memory is None:
            raise RuntimeError("no episodes begun: call start_episodes (or reset, then select_action) first")
        episodes = self._memory.valid.shape[0]
        if states.shape[0] != episodes:
            raise ValueError(
                f"got states of {states.shape[0]} episodes, but the demonstrations are of {episodes} "
                "(one collection per episode: the batches of states and demonstrations must match)"
            )
        features, self._history_cache = self.network.decode(
            self._memory, self.prepare_states(states).unsqueeze(1), self._history_cache
        )
        return features[:, -1]

    @torch.no_grad()
    def sample_action(self, states: Tensor, deterministic: bool = False) -> tuple[Tensor, Tensor, Tensor]:
        """A sampled action (B, A) (or (B,) indices; the distribution's mode if ``deterministic``), its
        log-probability and the value of the next states of the episodes begun by ``start_episodes``: how RL
        rollouts act, with the cache evaluation uses."""
        features = self._next_step_features(states)
        distribution = self.network.action_head.distribution(features)
        action = self.network.action_head.mode(features) if deterministic else distribution.sample()
        return action, distribution.log_prob(action), self.network.value(features)

    def evaluate_actions(
        self, sample: TrainingBatch, value_trunk_gradients: bool = True
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Log-probability, entropy and value (each (N_h,), flat in (episode, time) order) of the actions taken
        at every step of a packed sample of whole episodes (``sample.actions``: (N_h, A), or (N_h,) indices
        when discrete; raw states in ``sample.history``), with gradients: the PPO update's forward.
        ``value_trunk_gradients=False``: the value's gradients stop at the value head (the shared trunk's
        features are detached for it)."""
        features = self.sample_features(sample)
        distribution = self.network.action_head.distribution(features)
        return (
            distribution.log_prob(sample_actions(self.inputs, sample)),
            distribution.entropy(),
            self.network.value(features if value_trunk_gradients else features.detach()),
        )
