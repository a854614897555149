"""The studies' one shape (``lerobot_dcrl.experiments.studies``): a ``main``, and a ``markdown(report)`` (and a
``figure(report, png)`` where the study has one) that render a result from its stored report alone, so that every
committed ``results/<name>.json`` re-renders its committed ``.md`` exactly and its figure without error."""

import importlib
import json
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
STUDIES = sorted(
    p.stem for p in (REPO / "lerobot_dcrl" / "experiments" / "studies").glob("*.py") if p.stem != "__init__"
)
# the committed results of each study (the maze baselines: the planner's study, in datasets_build)
RESULTS = {
    "lerobot_dcrl.experiments.studies.few_shot_heldout": ["few_shot_metaworld"],
    "lerobot_dcrl.experiments.studies.demos_matter": ["demos_matter"],
    "lerobot_dcrl.experiments.studies.rl_vs_bc": ["rl_vs_bc", "rl_vs_bc_r2"],
    "lerobot_dcrl.experiments.studies.rl_improves_on_bc": ["rl_improves_on_bc"],
    "lerobot_dcrl.experiments.studies.maze_reward_scaling": ["maze_reward_scaling"],
    "lerobot_dcrl.experiments.studies.bc_sampler_quality": ["bc_sampler_quality"],
    "lerobot_dcrl.experiments.studies.demonstration_swap": ["door_close_demonstration_swap"],
    "lerobot_dcrl.experiments.studies.maze_few_shot": ["maze_few_shot"],
    "lerobot_dcrl.experiments.studies.ml45": [],  # no committed result yet (its cpu run: docs/results.md)
    "datasets_build.maze_baselines": ["maze_baselines", "maze_baselines_hidden_goal"],
}
COMMITTED = [(module, name) for module, names in RESULTS.items() for name in names]


def test_every_study_has_the_shape_and_every_committed_result_its_study():
    assert {f"lerobot_dcrl.experiments.studies.{s}" for s in STUDIES} <= set(RESULTS)
    for module in RESULTS:
        study = importlib.import_module(module)
        assert callable(study.main) and callable(study.markdown), module
    committed = {p.stem for p in (REPO / "results").glob("*.json")}
    assert committed == {name for _, name in COMMITTED}, committed ^ {name for _, name in COMMITTED}


@pytest.mark.parametrize(("module", "name"), COMMITTED, ids=[name for _, name in COMMITTED])
def test_a_committed_result_re_renders_from_its_json(module, name, tmp_path):
    study = importlib.import_module(module)
    report = json.loads((REPO / "results" / f"{name}.json").read_text())
    assert study.markdown(report) == (REPO / "results" / f"{name}.md").read_text()
    if hasattr(study, "figure") and (REPO / "results" / f"{name}.png").is_file():
        assert study.figure(report, tmp_path / f"{name}.png").stat().st_size > 0
