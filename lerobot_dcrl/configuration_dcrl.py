"""Configuration of the ``dcrl`` policy: the demonstration-conditioned transformer of DCRL (Dance et al., 2021).

Defaults are the paper's (supplementary Table 1 for the network, Table 3 for behaviour-cloning training,
section 3.3 for the sampling of demonstration collections). ``lerobot-train --policy.type=dcrl`` fills the
input/output features from the dataset; what the dataset's ``meta/dcrl_provenance.json`` says of its
demonstrations (their content, state-action or state-only; the paper's dims of the state; the action's kind and
size; the longest demonstration, ``demos.dataset.policy_inputs``) is read at training time and saved in
``config.json``.
"""

import logging
from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamWConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_dcrl.behaviour_cloning import BATCH_LAYOUTS, STATE_FEATURES
from lerobot_dcrl.checks import require_finite_numbers
from lerobot_dcrl.cli_errors import arm, policy_config_checks
from lerobot_dcrl.demos.dataset import DEMO_CONTENTS
from lerobot_dcrl.demos.keys import MAX_DEMOS
from lerobot_dcrl.demos.training import HISTORIES_PER_COLLECTION
from lerobot_dcrl.lerobot_compat import LEROBOT_07
from lerobot_dcrl.network.dcrl_network import DcrlArchitecture

HISTORY_MODES = ("full", "last_k")
BC_HISTORIES = ("whole", "prefix")
ACTION_SELECTIONS = ("mode", "sample")  # select_action: the distribution's mode, or a draw from it


@PreTrainedConfig.register_subclass("dcrl")
@dataclass
class DcrlConfig(PreTrainedConfig, DcrlArchitecture):
    """
    Network (Table 1): ``hidden_dim`` H=64, ``n_heads`` 8, ``feedforward_dim`` 512, ReLU,
    ``n_temporal_layers`` 2 and ``n_cross_demo_layers`` 2 (the axial demonstration encoder),
    ``n_decoder_layers`` 2 (the history decoder), policy and value MLPs ``head_hidden_dims`` (64, 64).

    Demonstrations: training collections hold n ~ Uniform{1..``max_demos``} distinct demonstrations of the
    sample's task (other than the sample's own episode); at evaluation the policy accepts 0..``max_demos``.
    ``max_demos=0`` is the paper's no-demonstration policy: trained and run without any demonstration.

    History: ``full`` (the paper's default) or ``last_k`` (the last ``history_k`` = 4 observations, the
    paper's no-history variant).

    State: the policy reads the dims ``state_indices`` of ``observation.state`` (all of them when unset), in the
    history and in the demonstrations. ``use_paper_state`` fills them with the paper's selection that the
    training dataset's provenance gives (its exporter wrote the benchmark registry's: 13 of Meta-World's 39,
    hand, object 1, object 2, goal, gripper; none on the mazes); unset, it applies exactly when the dataset has
    one, so the defaults build on any LeRobot dataset's features. The config knows no benchmark itself.

    Normalization: states are standardized INSIDE the policy with the training dataset's
    ``observation.state`` mean and std (``min_state_std`` floors the std, so that a coordinate that never
    moves in the training tasks, such as a second object that only some tasks have, cannot explode on a new
    task). It happens there, not in a processor, because training demonstrations are drawn from the dataset
    inside the policy and evaluation demonstrations arrive raw from the env: one function normalizes both.
    Actions (already in [-1, 1]) are not normalized, so action log-probabilities are in env units.

    Batch layout (how a training batch is computed, not what it computes): ``packed`` (the default) runs the
    network on the batch's real demonstration and history steps only, with attention over sequences bucketed
    by length (``lerobot_dcrl.network.ragged``); ``padded`` pads every collection to ``max_demos`` slots of the
    batch's longest demonstration and every history to the longest one (the reference: same loss and
    gradients, several times slower on expert episodes of uneven length). Last-k histories always use
    ``padded``.

    Optimizer (Table 3): AdamW, lr 1e-4, weight decay 1e-2, no gradient clipping; the paper's batch size is
    256 (``--batch_size=256``).
    """

    # Most demonstrations in a collection: training draws n ~ Uniform{1..max_demos}; evaluation accepts 0..max_demos
    # (0: the paper's no-demonstration policy, trained and run without any).
    max_demos: int = MAX_DEMOS
    # What each demonstration step holds: `state_action` or `state` (the state-only variant); set from the
    # training dataset's provenance when it has one.
    demo_content: str = "state_action"
    # The benchmark the training dataset's provenance names (`metaworld`, `maze`; set at training, saved with the
    # checkpoint; None: a dataset of another exporter): data for the model card's example evaluation only.
    dataset_benchmark: str | None = None
    # Longest demonstration the policy takes (steps; Meta-World's episodes are 500).
    demo_max_len: int = 500
    # `full` (the paper's): the whole history of the episode; `last_k`: the last history_k observations only
    # (the paper's no-history variant).
    history: str = "full"
    # Observations a `last_k` history keeps.
    history_k: int = 4
    # Select the paper's state, the selection the training dataset's provenance gives (13 of Meta-World's 39 dims:
    # hand, object 1, object 2, goal, gripper), in the history and the demonstrations. Unset: on exactly when the
    # dataset gives one (Meta-World's exports), off otherwise; true without one is an error.
    use_paper_state: bool | None = None
    # The dims of observation.state the policy reads, in order (unset: filled from use_paper_state when the
    # policy meets its features: the selection, or all dims). Saved with the checkpoint; give it to choose others.
    state_indices: list[int] | None = None
    # What the network sees of a state: `selected` (the paper's: the state_indices coordinates, standardized) or
    # `maze_egocentric` (the mazes; our representation choice, docs/deviations.md): those without the raw heading
    # in degrees, which wraps, plus the heading's cos and sin and the goal's offset ahead of and to the left of
    # the agent, in maze cells (lerobot_dcrl/envs/maze/state.py). In the history and the demonstrations alike;
    # saved with the checkpoint (one saved before this option reads as `selected`).
    state_features: str = "selected"
    # Floor of the training dataset's state std used to standardize states (a coordinate that never moves in
    # the training tasks cannot explode on a new one).
    min_state_std: float = 0.01
    # How a training batch is computed (same loss and gradients): `packed` (real steps only, attention over
    # length buckets) or `padded` (the reference).
    batch_layout: str = "packed"
    # The behaviour-cloning history of a sample: `whole` (the paper's, supplementary 3.3: the whole episode of
    # the frame lerobot-train draws, a loss at every step) or `prefix` (the episode up to that frame: this
    # project's earlier sampler, kept as the reference of benchmarks/bc_throughput.py; it under-trains the end
    # of every episode).
    bc_history: str = "whole"
    # Behaviour-cloning histories of one task decoded against one encoded collection (drawn from the task's
    # other episodes): the batch's histories are grouped by task, up to this many a group. 1: a collection per
    # history. The default was chosen by measurement (docs/benchmarks.md, docs/results.md).
    histories_per_collection: int = HISTORIES_PER_COLLECTION
    # Categorical action head over n_discrete_actions (an int64 action index); set from the training dataset's
    # action dtype when there is one.
    discrete_actions: bool = False
    # Discrete actions (the mazes' forward, backward, turn left, turn right).
    n_discrete_actions: int = 4
    # How select_action (lerobot-eval, lerobot-dcrl-eval) acts: `mode` (the protocol's deterministic actions: the
    # mean, or the most likely index) or `sample` (a draw from the action distribution, from torch's generator,
    # which lerobot-eval seeds; argmax actions can lock a maze agent against a wall). Set it at evaluation with
    # --policy.action_selection=sample; RL rollouts always sample.
    action_selection: str = "mode"

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "STATE": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
            "VISUAL": NormalizationMode.IDENTITY,
        }
    )

    # AdamW learning rate of lerobot-train (Table 3: 1e-4).
    optimizer_lr: float = 1e-4
    # AdamW's L2 regularization (Table 3: 1e-2).
    optimizer_weight_decay: float = 1e-2
    # Gradient-norm clipping (Table 3: none, 0).
    optimizer_grad_clip_norm: float = 0.0

    push_to_hub: bool = False

    if not LEROBOT_07:
        # LeRobot 0.7's parameter storage dtype (a field of its PreTrainedConfig, saved in every config.json), declared
        # on 0.6.1 so that a checkpoint saved with 0.7 loads there; 0.6.1 has no such setting, so only None (PyTorch's
        # default) is accepted.
        dtype: str | None = None

    def __post_init__(self):
        arm()  # under lerobot-train/lerobot-eval: this config's errors in one line
        super().__post_init__()
        if not LEROBOT_07 and self.dtype is not None:
            raise ValueError(f"policy.dtype={self.dtype} is LeRobot 0.7's parameter dtype; LeRobot 0.6.1 has no such "
                             "setting (a checkpoint saved with it loads only on LeRobot 0.7)")  # fmt: skip
        with policy_config_checks():
            require_finite_numbers(self, "policy.")
            if self.history not in HISTORY_MODES:
                raise ValueError(f"history must be one of {HISTORY_MODES}, got {self.history!r}")
            if self.batch_layout not in BATCH_LAYOUTS:
                raise ValueError(f"batch_layout must be one of {BATCH_LAYOUTS}, got {self.batch_layout!r}")
            if self.state_features not in STATE_FEATURES:
                raise ValueError(
                    f"state_features must be one of {STATE_FEATURES}, got {self.state_features!r}"
                )
            if self.action_selection not in ACTION_SELECTIONS:
                raise ValueError(
                    f"action_selection must be one of {ACTION_SELECTIONS}, got {self.action_selection!r}"
                )
            if self.demo_content not in DEMO_CONTENTS:
                raise ValueError(f"demo_content must be one of {DEMO_CONTENTS}, got {self.demo_content!r}")
            if self.bc_history not in BC_HISTORIES:
                raise ValueError(f"bc_history must be one of {BC_HISTORIES}, got {self.bc_history!r}")
            if self.histories_per_collection < 1:
                raise ValueError(
                    f"histories_per_collection must be >= 1, got {self.histories_per_collection}"
                )
            if self.max_demos < 0:
                raise ValueError(
                    f"max_demos must be >= 0 (0: the no-demonstration policy), got {self.max_demos}"
                )
            if self.n_obs_steps != 1:
                raise ValueError("dcrl keeps its own history of observations: n_obs_steps must be 1")

    def validate_features(self) -> None:
        if self.robot_state_feature is None:
            raise ValueError(f"dcrl needs a {OBS_STATE!r} input feature")
        if self.action_feature is None:
            raise ValueError(f"dcrl needs an {ACTION!r} output feature")
        (state_dim,) = self.robot_state_feature.shape
        self.resolve_state_indices(state_dim)

    def resolve_state_indices(
        self, state_dim: int, paper_selection: tuple[int, ...] | None = None
    ) -> list[int]:
        """The dims of ``state_dim``-dim states the policy reads; fills ``use_paper_state`` and ``state_indices``
        when unset, from ``paper_selection`` (the training dataset's, ``demos.dataset.policy_inputs``) or all dims."""
        if self.state_indices is None:
            if self.use_paper_state is None:
                self.use_paper_state = paper_selection is not None
                logging.info("dcrl: use_paper_state=%s (the dataset gives %s)", self.use_paper_state,
                             "the paper's selection" if paper_selection else "no selection")  # fmt: skip
            if self.use_paper_state and paper_selection is None:
                raise ValueError(
                    "use_paper_state selects the paper's state, which the training dataset's provenance gives "
                    "(meta/dcrl_provenance.json of lerobot-dcrl-export), but none was given (a dataset of another "
                    "exporter, or a checkpoint saved without state_indices): pass --policy.state_indices or "
                    "--policy.use_paper_state=false"
                )
            self.state_indices = list(paper_selection) if self.use_paper_state else list(range(state_dim))
        if not self.state_indices or not all(0 <= i < state_dim for i in self.state_indices):
            raise ValueError(
                f"state_indices must name dims of the {state_dim}-dim {OBS_STATE}, got {self.state_indices}"
            )
        return self.state_indices

    @property
    def history_window(self) -> int | None:
        return self.history_k if self.history == "last_k" else None

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> None:
        return None

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None
