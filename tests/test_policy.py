"""The dcrl policy under LeRobot's policy contract (adapted from LeRobot's tests/policies/test_policies.py)."""

import inspect
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import get_policy_class, make_policy_config, make_pre_post_processors
from lerobot.processor import PolicyProcessorPipeline

from datasets_build.export import DEFAULT_REPO_ID, subset_dataset
from lerobot_dcrl.configuration_dcrl import DcrlConfig
from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.demos.training import TrainingBatch, sample_training_batch
from lerobot_dcrl.envs import metaworld_tasks
from lerobot_dcrl.modeling_dcrl import DcrlPolicy

FEATURES = {
    "input_features": {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(39,))},
    "output_features": {"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))},
}


def _policy(**overrides) -> DcrlPolicy:
    torch.manual_seed(0)
    return DcrlPolicy(make_policy_config("dcrl", device="cpu", **FEATURES, **overrides))


def test_policy_and_config_classes_are_found_by_name():
    policy_cls = get_policy_class("dcrl")
    assert policy_cls is DcrlPolicy and policy_cls.name == "dcrl"
    config = make_policy_config("dcrl")
    assert issubclass(
        config.__class__, inspect.signature(policy_cls.__init__).parameters["config"].annotation
    )


def test_defaults_are_the_papers():
    config = DcrlConfig()
    assert (config.hidden_dim, config.n_heads, config.feedforward_dim) == (64, 8, 512)
    assert (config.n_temporal_layers, config.n_cross_demo_layers, config.n_decoder_layers) == (2, 2, 2)
    assert config.head_hidden_dims == [64, 64] and config.max_demos == 5 and not config.push_to_hub
    optimizer = config.get_optimizer_preset()
    assert (optimizer.lr, optimizer.weight_decay, optimizer.grad_clip_norm) == (1e-4, 1e-2, 0.0)


def test_policy_builds_without_dataset(tmp_path):
    policy = _policy()
    assert policy.bank is None
    with pytest.raises(RuntimeError, match="needs its dataset"):
        policy.forward({"episode_index": torch.zeros(1), "index": torch.zeros(1)})


def test_save_and_load_round_trip_exactly(tmp_path):
    policy = _policy(history="last_k", demo_content="state")
    policy.state_mean.fill_(0.3)
    policy.save_pretrained(tmp_path)
    loaded = DcrlPolicy.from_pretrained(tmp_path)
    assert loaded.config.history == "last_k" and loaded.config.demo_content == "state"
    original, restored = policy.state_dict(), loaded.state_dict()
    assert original.keys() == restored.keys()
    for key in original:
        torch.testing.assert_close(restored[key], original[key], rtol=0, atol=0)


def test_processors_resolve_and_round_trip(tmp_path):
    config = make_policy_config("dcrl", device="cpu", **FEATURES)
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=None)
    preprocessor.save_pretrained(tmp_path)

    reloaded = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    batch = {"observation.state": torch.randn(39), "observation.demos": torch.randn(1, 2, 5, 43), "task": "t"}
    out = reloaded(batch)
    assert out["observation.state"].shape == (1, 39) and out["observation.demos"].shape == (1, 2, 5, 43)
    action = torch.rand(1, 4)
    torch.testing.assert_close(postprocessor(action), action)  # actions are not normalized


def _episode_inputs(n=3, steps=12, batch=2):
    generator = torch.Generator().manual_seed(1)
    demos = torch.randn(batch, n, 20, 43, generator=generator)
    lengths = torch.tensor([[20, 7, 12], [5, 20, 9]])[:batch, :n]
    states = torch.randn(batch, steps, 39, generator=generator)
    return demos, lengths, states


@pytest.mark.parametrize("history", ["full", "last_k"])
def test_cached_select_action_equals_recomputing_everything_each_step(history):
    policy = _policy(history=history).eval()
    demos, lengths, states = _episode_inputs()
    policy.reset()
    with torch.no_grad():
        for t in range(states.shape[1]):
            batch = {
                "observation.state": states[:, t],
                "observation.demos": demos,
                "observation.demo_lengths": lengths,
            }
            cached = policy.select_action(batch)
            features = policy.network(
                policy.prepare_demos(demos, lengths), lengths, policy.prepare_states(states[:, : t + 1])
            )
            torch.testing.assert_close(
                cached, policy.network.action_head.mode(features[:, -1]), atol=1e-5, rtol=1e-5
            )
    policy.reset()
    assert policy._memory is None and policy._history_cache is None


def test_sampled_action_selection_draws_from_the_distribution_seeded_by_torch():
    """``action_selection=sample``: select_action draws from the action distribution (not its mode), the same draw
    for the same torch seed (lerobot-eval seeds it); ``mode`` is the mean whatever the seed; the protocol's
    ``--policy.action_selection`` overrides a checkpoint's value."""
    demos, lengths, states = _episode_inputs()
    batch = {
        "observation.state": states[:, 0],
        "observation.demos": demos,
        "observation.demo_lengths": lengths,
    }

    def act(selection: str, seed: int) -> torch.Tensor:
        policy = _policy(action_selection=selection).eval()
        torch.manual_seed(seed)
        with torch.no_grad():
            return policy.select_action(batch)

    assert torch.equal(act("mode", 1), act("mode", 2))
    assert torch.equal(act("sample", 1), act("sample", 1)) and not torch.equal(
        act("sample", 1), act("sample", 2)
    )
    assert not torch.equal(act("sample", 1), act("mode", 1))
    with pytest.raises(ValueError, match="action_selection must be one of"):
        _policy(action_selection="argmax")


def test_demonstrations_are_encoded_once_per_episode(monkeypatch):
    policy = _policy().eval()
    demos, lengths, states = _episode_inputs()
    calls = []
    original = policy.network.encode
    monkeypatch.setattr(policy.network, "encode", lambda *a: calls.append(1) or original(*a))
    for _ in range(2):
        policy.reset()
        for t in range(5):
            policy.select_action(
                {
                    "observation.state": states[:, t],
                    "observation.demos": demos,
                    "observation.demo_lengths": lengths,
                }
            )
    assert len(calls) == 2


def test_an_explicit_empty_collection_is_the_n_zero_condition_and_no_key_is_refused():
    """``--env.n_demos=0`` (``observation.demo_lengths`` = [0]) acts with no demonstration; a batch with no
    demonstration key at all is refused (a forgotten ``--env.n_demos``)."""
    policy = _policy().eval()
    states = torch.randn(3, 39)
    empty = {"observation.state": states, "observation.demo_lengths": torch.zeros(3, 1)}
    assert policy.select_action(empty).shape == (3, 4)
    policy.reset()
    padded = {
        **empty,
        "observation.demos": torch.zeros(3, 1, 4, 43),
    }  # zero-length slots are no demonstration
    torch.testing.assert_close(policy.select_action(padded), (policy.reset(), policy.select_action(empty))[1])
    policy.reset()
    with pytest.raises(ValueError, match=r"pass --env\.n_demos=N"):
        policy.select_action({"observation.state": states})


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"observation.demos": torch.randn(2, 3, 20, 40)}, r"must be \(batch, n, T, 43\)"),
        ({"observation.state": torch.randn(2, 13)}, "has 13 dims, expected 39"),
        ({"observation.demos": torch.full((2, 3, 20, 43), float("nan"))}, "NaN"),
        (
            {"observation.demos": torch.randn(2, 6, 20, 43), "observation.demo_lengths": torch.ones(2, 6)},
            "6 demonstrations, more than max_demos=5",
        ),
        ({"observation.demo_lengths": torch.tensor([[4, -4, 2], [3, 3, 3]])}, "must be >= 0, got -4"),
        ({"observation.demo_lengths": torch.tensor([[4.5, 2, 2], [3, 3, 3]])}, "whole numbers of steps"),
        (
            {"observation.demo_lengths": torch.tensor([[21, 2, 2], [3, 3, 3]])},
            "up to 21 steps, but the demonstrations hold 20",
        ),
    ],
)
def test_bad_inputs_are_clear_errors(change, message):
    demos, lengths, states = _episode_inputs()
    batch = {
        "observation.state": states[:, 0],
        "observation.demos": demos,
        "observation.demo_lengths": lengths,
    }
    with pytest.raises(ValueError, match=message):
        _policy().eval().select_action({**batch, **change})


def test_paper_state_needs_the_datasets_selection():
    """``use_paper_state`` without a dataset that gives the paper's selection (here: none at all) is refused in one
    line; the config never guesses the benchmark from the state's size."""
    with pytest.raises(
        ValueError, match="use_paper_state selects the paper's state, which the training dataset"
    ):
        _policy(use_paper_state=True)
    assert _policy().config.state_indices == list(range(39))  # unset, no dataset: every dim


def _another_robots_dataset(root) -> LeRobotDataset:
    """A small LeRobot dataset of a 6-joint arm (6-dim state and action, not Meta-World's, not exported by
    this project): 2 tasks x 3 episodes x 12 frames."""
    features = {
        "observation.state": {"dtype": "float32", "shape": (6,), "names": None},
        "action": {"dtype": "float32", "shape": (6,), "names": None},
    }
    dataset = LeRobotDataset.create(
        "local/so100_like", fps=30, features=features, root=root, use_videos=False
    )
    rng = np.random.default_rng(0)
    for task in ("pick the cube", "open the drawer"):
        for _ in range(3):
            for _ in range(12):
                dataset.add_frame({
                    "observation.state": rng.normal(size=6).astype(np.float32),
                    "action": rng.uniform(-1, 1, size=6).astype(np.float32),
                    "task": task,
                })  # fmt: skip
            dataset.save_episode()
    dataset.finalize()
    return LeRobotDataset("local/so100_like", root=root)


def test_default_dcrl_builds_trains_saves_and_loads_on_another_robots_dataset(tmp_path):
    """As LeRobot tests its in-tree policies: the default config on a dataset's features, one training step,
    save_pretrained / from_pretrained with exactly equal parameters."""
    from lerobot.policies.factory import make_policy
    from lerobot.utils.feature_utils import dataset_to_policy_features

    dataset = _another_robots_dataset(tmp_path / "so100_like")
    config = make_policy_config("dcrl", device="cpu")
    features = dataset_to_policy_features(dataset.meta.features)
    config.input_features = {k: f for k, f in features.items() if f.type is not FeatureType.ACTION}
    config.output_features = {k: f for k, f in features.items() if f.type is FeatureType.ACTION}
    policy = make_policy(config, ds_meta=dataset.meta)
    assert policy.config.use_paper_state is False  # the paper's 13-dim selection is for 39-dim states only

    loader = torch.utils.data.DataLoader(dataset, batch_size=8, shuffle=True)
    optimizer = torch.optim.AdamW(policy.parameters(), lr=1e-3)
    before = {k: v.clone() for k, v in policy.state_dict().items()}
    loss, _ = policy.forward(next(iter(loader)))
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    assert torch.isfinite(loss) and any(not torch.equal(before[k], v) for k, v in policy.state_dict().items())

    policy.save_pretrained(tmp_path / "checkpoint")
    loaded = DcrlPolicy.from_pretrained(tmp_path / "checkpoint")
    assert loaded.config.use_paper_state is False
    reloaded = loaded.state_dict()
    assert set(reloaded) == set(policy.state_dict())
    assert all(torch.equal(v, reloaded[k]) for k, v in policy.state_dict().items())


def _packed(demos, lengths, states, actions) -> TrainingBatch:
    """Padded (B, n, T, d) demonstrations and (B, t, ...) whole histories as a packed sample."""
    valid = torch.arange(demos.shape[2]) < lengths.unsqueeze(-1)
    history_lengths = np.full(states.shape[0], states.shape[1])
    return TrainingBatch(
        demos[valid].numpy(),
        lengths.numpy(),
        states.flatten(0, 1).numpy(),
        actions.flatten(0, 1).numpy(),
        history_lengths,
    )


def test_evaluate_actions_gives_log_prob_entropy_value_with_gradients():
    policy = _policy()
    demos, lengths, states = _episode_inputs()
    sample = _packed(demos, lengths, states, torch.rand(2, 12, 4) * 2 - 1)
    log_prob, entropy, value = policy.evaluate_actions(sample)
    assert log_prob.shape == entropy.shape == value.shape == (2 * 12,)
    (log_prob.sum() + value.sum()).backward()
    assert policy.network.demo_embedding.weight.grad.abs().sum() > 0


# -- training on a real exported dataset -------------------------------------------------------------------
def _training_policy(root):
    meta = LeRobotDatasetMetadata(DEFAULT_REPO_ID, root=root)
    config = make_policy_config("dcrl", device="cpu", max_demos=5, **FEATURES)
    return DcrlPolicy(config, dataset_stats=meta.stats, dataset_meta=meta)


@pytest.mark.parametrize("prefix", [False, True], ids=["whole", "prefix"])
def test_training_samples_follow_the_papers_protocol(exported_root, prefix):
    """Whole histories (the paper's sample): every step of the history's episode, with the demonstrator's
    action as its target; the prefix reference stops at the drawn frame."""
    bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, exported_root)
    episodes = np.repeat(bank.episode_index, 5)
    frames = np.minimum(np.tile(np.arange(5) * 7, len(bank.episode_index)), np.repeat(bank.lengths, 5) - 1)
    rows = bank.rows_of_episodes(episodes)
    batch = sample_training_batch(
        bank, episodes, max_demos=5, rng=np.random.default_rng(0), frame_index=frames if prefix else None
    ).padded()
    for i, row in enumerate(rows):
        used = batch.demo_lengths[i] > 0
        assert 1 <= used.sum() <= 5
        start, steps = bank.starts[row], frames[i] + 1 if prefix else bank.lengths[row]
        assert batch.history_lengths[i] == steps
        np.testing.assert_array_equal(batch.history[i, :steps], bank.states[start : start + steps])
        np.testing.assert_array_equal(batch.actions[i, :steps], bank.actions[start : start + steps])
        for demo, length in zip(batch.demos[i][used], batch.demo_lengths[i][used], strict=True):
            matches = [
                e for e in bank.episodes_of(bank.tasks[bank.task_ids[row]])
                if bank.lengths[e] == length and np.array_equal(bank.states[bank.starts[e]], demo[0, :39])
            ]  # fmt: skip
            assert matches and row not in matches  # a demonstration of the same task, never the own episode


def test_behaviour_cloning_on_lerobot_batches_lowers_the_loss(exported_root):
    policy = _training_policy(exported_root)
    assert policy.state_std.ne(1).any()  # standardization from the dataset's statistics
    dataset = LeRobotDataset(DEFAULT_REPO_ID, root=exported_root)
    batch = next(iter(torch.utils.data.DataLoader(dataset, batch_size=16, shuffle=True)))
    optimizer = torch.optim.AdamW(policy.parameters(), lr=1e-3)
    losses = []
    for _ in range(15):
        loss, info = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(info["bc_loss"])
    assert losses[-1] < 0.5 * losses[0]
    per_sample, _ = policy.forward(batch, reduction="none")
    assert per_sample.shape == (16,)


def test_a_folds_training_subset_holds_no_test_task(exported_root, tmp_path):
    train_tasks = [t for t in metaworld_tasks.fold_train_tasks(1) if t in ("reach-v3", "push-v3")]
    assert train_tasks == ["push-v3"]  # reach-v3 is one of fold 1's test tasks
    subset = subset_dataset(exported_root, train_tasks, tmp_path / "fold1_train")
    meta = LeRobotDatasetMetadata(DEFAULT_REPO_ID, root=subset)
    assert set(meta.tasks.index) == {metaworld_tasks.task_description("push-v3")}
    policy = _training_policy(subset)
    assert policy.bank.tasks == [metaworld_tasks.task_description("push-v3")]


def test_forward_and_select_action_do_not_mutate_their_inputs(exported_root):
    """As LeRobot's test_policy checks: the batch and the observation come out unchanged."""
    policy = _training_policy(exported_root)
    batch = next(
        iter(torch.utils.data.DataLoader(LeRobotDataset(DEFAULT_REPO_ID, root=exported_root), batch_size=4))
    )
    before = {k: v.clone() for k, v in batch.items() if isinstance(v, torch.Tensor)}
    policy.forward(batch)
    demos, lengths, states = _episode_inputs()
    observation = {
        "observation.state": states[:, 0],
        "observation.demos": demos,
        "observation.demo_lengths": lengths,
    }
    observation_before = {k: v.clone() for k, v in observation.items()}
    policy.eval().select_action(observation)
    for inputs, originals in ((batch, before), (observation, observation_before)):
        for key, value in originals.items():
            torch.testing.assert_close(inputs[key], value, rtol=0, atol=0)


def test_uniform_frames_are_uniform_over_frames_not_episodes(exported_root):
    """The sampler the GPU path, the RL stage's imitation term and the benchmark share draws frames as
    lerobot-train does: a long episode is drawn in proportion to its length."""
    from lerobot_dcrl.demos.training import uniform_frames

    bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, exported_root)
    episodes, frames = uniform_frames(bank, 20_000, np.random.default_rng(0))
    rows = bank.rows_of_episodes(episodes)
    assert (frames >= 0).all() and (frames < bank.lengths[rows]).all()
    share = np.bincount(rows, minlength=len(bank.lengths)) / len(rows)
    np.testing.assert_allclose(share, bank.lengths / bank.lengths.sum(), atol=0.02)


def test_the_state_selection_round_trips_through_a_checkpoint(exported_root, tmp_path):
    """The paper's selection reaches the policy as data: the export's provenance (``policy_inputs``, the
    benchmark registry's) gives it, the policy trained on that dataset reads it, saves it with the checkpoint and
    reads it back; a checkpoint saved without ``state_indices`` (use_paper_state: true) is refused in one line
    (the committed ones carry it); an explicit selection is the one the network reads."""
    import json

    from lerobot_dcrl.demos.dataset import PROVENANCE_FILE, policy_inputs
    from lerobot_dcrl.envs.metaworld_tasks import PAPER_STATE_INDICES

    provenance = json.loads((exported_root / PROVENANCE_FILE).read_text())
    assert provenance["policy_inputs"]["paper_state_indices"] == list(PAPER_STATE_INDICES)
    assert policy_inputs(exported_root).demo_max_len == 500 and policy_inputs(exported_root).action_size == 4
    policy = _training_policy(exported_root)
    assert policy.config.use_paper_state and policy.config.state_indices == list(PAPER_STATE_INDICES)
    assert policy.config.dataset_benchmark == "metaworld"
    policy.save_pretrained(tmp_path / "new")
    saved = json.loads((tmp_path / "new" / "config.json").read_text())
    assert saved["state_indices"] == list(PAPER_STATE_INDICES)
    loaded = DcrlPolicy.from_pretrained(tmp_path / "new")
    assert loaded.config.state_indices == list(PAPER_STATE_INDICES)
    for name, value in policy.state_dict().items():
        assert torch.equal(loaded.state_dict()[name], value), name

    saved.pop("state_indices")  # as written before the field existed (use_paper_state: true)
    (tmp_path / "new" / "config.json").write_text(json.dumps(saved))
    with pytest.raises(ValueError, match=r"pass --policy\.state_indices"):
        DcrlPolicy.from_pretrained(tmp_path / "new")

    chosen = DcrlPolicy(make_policy_config("dcrl", device="cpu", state_indices=[0, 1, 2], **FEATURES))
    assert chosen.inputs.observation_dim != policy.inputs.observation_dim
    with pytest.raises(ValueError, match="state_indices must name dims of the 39-dim"):
        DcrlPolicy(make_policy_config("dcrl", device="cpu", state_indices=[39], **FEATURES))


MAZE_FEATURES = {
    "input_features": {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(7,))},
    "output_features": {"action": PolicyFeature(type=FeatureType.ACTION, shape=(1,))},
}


def _maze_policy(**overrides) -> DcrlPolicy:
    torch.manual_seed(0)
    policy = DcrlPolicy(
        make_policy_config("dcrl", device="cpu", discrete_actions=True, **MAZE_FEATURES, **overrides)
    )
    policy.inputs.set_state_statistics([400, 400, 0, 0, 400, 400, 180], [200, 200, 5, 5, 200, 200, 104])
    return policy.eval()


def _maze_state(heading: float, position=(300.0, 500.0), goal=(600.0, 100.0)) -> torch.Tensor:
    return torch.tensor([[*position, 1.0, -2.0, *goal, heading]])


def test_the_egocentric_maze_input_wraps_the_heading_and_turns_the_goal_into_the_agents_frame():
    policy = _maze_policy(state_features="maze_egocentric")
    near = (policy.prepare_states(_maze_state(359.0)) - policy.prepare_states(_maze_state(1.0))).norm()
    raw = _maze_policy()
    far = (raw.prepare_states(_maze_state(359.0)) - raw.prepare_states(_maze_state(1.0))).norm()
    assert near < 0.1 and far > 3  # 2 degrees apart: a 2-degree turn of the goal's offset, not a wrap
    # facing +x with the goal 300 units ahead and 400 to the right: ahead 1.5 cells, left -2 cells
    features = policy.prepare_states(_maze_state(0.0, (300.0, 500.0), (600.0, 100.0)))[0, -4:]
    torch.testing.assert_close(features, torch.tensor([1.0, 0.0, 1.5, -2.0]))
    turned = policy.prepare_states(_maze_state(90.0, (300.0, 500.0), (600.0, 100.0)))[0, -4:]  # facing +y
    torch.testing.assert_close(turned, torch.tensor([0.0, 1.0, -2.0, -1.5]), atol=1e-6, rtol=0)
    assert policy.inputs.observation_dim == 6 + 4  # the raw heading replaced by its 4 egocentric features
    with pytest.raises(ValueError, match="maze's 7-value state"):
        _policy(state_features="maze_egocentric")


def test_the_egocentric_input_acts_alike_in_evaluation_rl_rollouts_and_training_and_round_trips(tmp_path):
    """One episode through lerobot-eval's path (select_action, cached), the RL rollouts' (sample_action's mode)
    and the training forward (the whole history at once): the same actions; the option is saved with the
    checkpoint, and a checkpoint saved without it reads as the paper's input."""
    policy = _maze_policy(state_features="maze_egocentric")
    generator = torch.Generator().manual_seed(3)
    states = torch.rand(2, 9, 7, generator=generator) * torch.tensor([800, 800, 10, 10, 800, 800, 360])
    demos = torch.cat(
        [torch.rand(2, 2, 6, 7, generator=generator) * 360, torch.randint(0, 4, (2, 2, 6, 1)).float()], -1
    )
    lengths = torch.tensor([[6, 3], [4, 6]])
    policy.reset()
    with torch.no_grad():
        evaluated = [policy.select_action({"observation.state": states[:, t], "observation.demos": demos,
                                           "observation.demo_lengths": lengths}) for t in range(9)]  # fmt: skip
        policy.start_episodes(demos, lengths)
        rolled = [policy.sample_action(states[:, t], deterministic=True)[0] for t in range(9)]
        features = policy.network(
            policy.prepare_demos(demos, lengths), lengths, policy.prepare_states(states)
        )
        trained = policy.network.action_head.mode(features)
    for t in range(9):
        assert torch.equal(evaluated[t].reshape(-1), rolled[t].reshape(-1))
        assert torch.equal(rolled[t].reshape(-1), trained[:, t].reshape(-1))
    policy.save_pretrained(tmp_path / "ego")
    loaded = DcrlPolicy.from_pretrained(tmp_path / "ego")
    assert loaded.config.state_features == "maze_egocentric" and loaded.inputs.observation_dim == 10
    committed = DcrlPolicy.from_pretrained(Path(__file__).parent.parent / "pretrained" / "dcrl_maze_cpu")
    assert committed.config.state_features == "selected" and committed.inputs.observation_dim == 7
    state = _maze_state(10.0)
    expected = (state - committed.state_mean) / committed.state_std.clamp_min(committed.config.min_state_std)
    torch.testing.assert_close(committed.prepare_states(state), expected[..., committed.inputs.state_indices])
