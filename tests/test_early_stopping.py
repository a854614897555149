"""Early stopping (Tables 3 and 4): held-out episodes, their validation loss, the checkpoint it selects."""

import json

import pytest

from datasets_build.export import ExportSettings, export_dataset
from lerobot_dcrl.demos.dataset import DemonstrationBank, episodes_by_task, read_provenance
from lerobot_dcrl.envs.benchmarks import MAZE
from lerobot_dcrl.experiments import stages
from lerobot_dcrl.modeling_dcrl import DcrlPolicy
from lerobot_dcrl.training.early_stopping import held_out_episodes, validation_loss


def test_the_last_share_of_each_task_is_held_out_and_two_episodes_stay():
    by_task = {"a": [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], "b": [10, 11, 12], "c": [13, 14]}
    assert held_out_episodes(by_task, 0.25) == [7, 8, 9, 12]  # ceil(2.5) of a, one of b, none of c (too few)
    assert held_out_episodes(by_task, 0.9) == [2, 3, 4, 5, 6, 7, 8, 9, 12]  # two of a stay to train on
    assert held_out_episodes(by_task, 0.0) == []
    with pytest.raises(ValueError, match="held-out share"):
        held_out_episodes(by_task, 1.0)


@pytest.fixture(scope="module")
def maze_four(tmp_path_factory):
    """2 mazes x 4 planner episodes: one of each maze is held out at share 0.25."""
    root = tmp_path_factory.mktemp("early") / "maze"
    return export_dataset(["MAP01", "MAP02"], root, ExportSettings(episodes=4, benchmark="maze", expert="planner"),
                          MAZE.repo_id)  # fmt: skip


@pytest.mark.slow
def test_behaviour_cloning_with_early_stopping_trains_without_the_held_out_episodes_and_picks_the_best(
    maze_four, tmp_path
):
    budget = stages.BCBudget(steps=4, batch_size=4, save_freq=2, early_stopping_share=0.25)
    chosen = stages.behaviour_cloning(MAZE, maze_four, tmp_path / "bc", budget, "cpu")

    held_out = held_out_episodes(episodes_by_task(MAZE.repo_id, maze_four), 0.25)
    assert len(held_out) == 2  # the last episode of each maze
    fit = maze_four.with_name("maze_fit0.25")
    assert sum(len(e) for e in episodes_by_task(MAZE.repo_id, fit).values()) == 6  # trained on the other six
    assert read_provenance(fit)["held_out"]["episodes"] == held_out

    record = json.loads((tmp_path / "bc" / stages.EARLY_STOPPING_FILE).read_text())
    losses = {int(step): loss for step, loss in record["losses"].items()}
    assert set(losses) == {2, 4} and record["selected_step"] == min(losses, key=losses.get)
    assert (
        chosen == tmp_path / "bc" / record["selected"]
        and chosen.parent.name == f"{record['selected_step']:06d}"
    )

    bank = DemonstrationBank.from_dataset(MAZE.repo_id, maze_four)
    policy = DcrlPolicy.from_pretrained(chosen)
    assert validation_loss(policy, bank, held_out) == pytest.approx(
        losses[record["selected_step"]]
    )  # same frames
    # a second call returns the recorded choice without training or validating again
    assert stages.behaviour_cloning(MAZE, maze_four, tmp_path / "bc", budget, "cpu") == chosen
