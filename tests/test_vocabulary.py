"""One command vocabulary, LeRobot's: console scripts ``lerobot-dcrl-*``, flags in draccus's style
(``--output_dir``, ``--policy.path``, ``--dataset.root``, ``--eval.n_episodes``; no dashes inside a name),
and every flag of the commands' draccus configs explained in their ``--help``."""

import dataclasses
import re
import subprocess
import tomllib
import typing
from pathlib import Path

import pytest

from datasets_build import export, maze_baselines, ppo_experts
from lerobot_dcrl.evaluation import eval_table
from lerobot_dcrl.experiments import cli, pretrained
from lerobot_dcrl.experiments.studies import (
    bc_sampler_quality,
    demonstration_swap,
    demos_matter,
    few_shot_heldout,
    maze_few_shot,
    maze_reward_scaling,
    ml45,
    rl_improves_on_bc,
    rl_vs_bc,
)
from lerobot_dcrl.training import finetune, reptile
from tests.cli import BIN, load_tool

carry, gpu_path = load_tool("carry"), load_tool("gpu_path")

REPO = Path(__file__).resolve().parent.parent
FLAG = re.compile(r"^--[a-z0-9_]+(\.[a-z0-9_*]+)*$")
TOOLS = ("export", "train-experts", "rl", "eval", "finetune", "reptile", "experiment")


def test_console_scripts_are_named_like_lerobots():
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert set(scripts) == {f"lerobot-dcrl-{tool}" for tool in TOOLS}


def test_no_console_script_builds_its_flags_with_argparse():
    """Every console script's ``main`` parses a draccus config (LeRobot's way): none imports argparse."""
    import ast
    import importlib

    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    for script, target in scripts.items():
        module = importlib.import_module(target.split(":")[0])
        tree = ast.parse(Path(module.__file__).read_text())
        imported = {
            alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names
        }
        imported |= {
            node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module
        }
        assert "argparse" not in imported, f"{script} ({target}) imports argparse"


@pytest.mark.slow
@pytest.mark.parametrize("tool", ["rl", "eval"])
def test_draccus_tools_flags_are_in_the_same_style(tool):
    result = subprocess.run(
        [BIN / f"lerobot-dcrl-{tool}", "--help"], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr[-2000:]
    flags = {f.rstrip(".") for f in re.findall(r"(?<![\w-])--[A-Za-z0-9_.*-]+", result.stdout)} - {"--help"}
    assert flags and not [f for f in flags if not FLAG.match(f)], sorted(
        f for f in flags if not FLAG.match(f)
    )
    expected = {"rl": {"--env_eval_freq", "--eval.n_episodes", "--output_dir"},
                "eval": {"--eval.n_episodes", "--eval.batch_size", "--output_dir"}}[tool]  # fmt: skip
    assert expected <= flags


def _leaf_flags(config_class: type, prefix: str = "") -> list[str]:
    flags = []
    for field in dataclasses.fields(config_class):
        kind = typing.get_type_hints(config_class)[field.name]
        if dataclasses.is_dataclass(kind) and kind.__module__.startswith("lerobot."):
            continue  # LeRobot's own config (--wandb.*), documented by LeRobot
        if dataclasses.is_dataclass(kind):
            flags += _leaf_flags(kind, f"{prefix}{field.name}.")
        else:
            flags.append(f"{prefix}{field.name}")
    return flags


DRACCUS_COMMANDS = {
    "export": (export.ExportConfig, "lerobot-dcrl-export"),
    "finetune": (finetune.FinetuneConfig, "lerobot-dcrl-finetune"),
    "reptile": (reptile.ReptileConfig, "lerobot-dcrl-reptile"),
    "train-experts": (ppo_experts.TrainExpertsConfig, "lerobot-dcrl-train-experts"),
    "experiment run": (cli.RunConfig, "lerobot-dcrl-experiment run"),
    "experiment report": (cli.ReportConfig, "lerobot-dcrl-experiment report"),
    "few_shot_heldout": (
        few_shot_heldout.FewShotHeldoutConfig,
        "lerobot_dcrl.experiments.studies.few_shot_heldout",
    ),
    "demos_matter": (demos_matter.DemosMatterConfig, "lerobot_dcrl.experiments.studies.demos_matter"),
    "pretrained": (pretrained.PublishConfig, "lerobot_dcrl.experiments.pretrained"),
    "eval_table": (eval_table.EvalTableConfig, "lerobot_dcrl.evaluation.eval_table"),
    "carry": (carry.CarryConfig, "tools/carry.py"),
    "rl_improves_on_bc": (
        rl_improves_on_bc.ProofSettings,
        "lerobot_dcrl.experiments.studies.rl_improves_on_bc",
    ),
    "rl_vs_bc": (rl_vs_bc.RLvsBCConfig, "lerobot_dcrl.experiments.studies.rl_vs_bc"),
    "maze_few_shot": (maze_few_shot.MazeFewShotConfig, "lerobot_dcrl.experiments.studies.maze_few_shot"),
    "ml45": (ml45.ML45Config, "lerobot_dcrl.experiments.studies.ml45"),
    "maze_baselines": (maze_baselines.MazeBaselinesConfig, "datasets_build.maze_baselines"),
    "bc_sampler_quality": (
        bc_sampler_quality.BCSamplerQualityConfig,
        "lerobot_dcrl.experiments.studies.bc_sampler_quality",
    ),
    "demonstration_swap": (
        demonstration_swap.DemonstrationSwapConfig,
        "lerobot_dcrl.experiments.studies.demonstration_swap",
    ),
    "maze_reward_scaling": (
        maze_reward_scaling.SummaryConfig,
        "lerobot_dcrl.experiments.studies.maze_reward_scaling",
    ),
    "gpu_path pack": (gpu_path.PackConfig, "tools/gpu_path.py pack"),
    "gpu_path checkpoint": (gpu_path.CheckpointConfig, "tools/gpu_path.py checkpoint"),
}


def _imports(path: Path) -> set[str]:
    """The modules a file imports (``import a.b``, ``from a.b import c``: ``a.b``), read with ast."""
    import ast

    tree = ast.parse(path.read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    return imported | {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}


def test_no_experiment_script_builds_its_flags_with_argparse():
    """Every ``python -m`` command of the package (a module with a ``main``) parses a draccus config and is listed
    above (so its --help is checked); the console scripts' modules are checked above."""
    modules = {
        ".".join(p.relative_to(REPO).with_suffix("").parts): p
        for p in (REPO / "lerobot_dcrl").rglob("*.py") if "def main(" in p.read_text()
    }  # fmt: skip
    consoles = {target.split(":")[0] for target in
                tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"].values()}  # fmt: skip
    listed = {prog.split()[0] for _, prog in DRACCUS_COMMANDS.values() if prog.startswith("lerobot_dcrl.")}
    assert set(modules) - consoles == listed
    for name, path in modules.items():
        assert "argparse" not in _imports(path), f"{name} imports argparse"


def test_no_benchmark_or_script_builds_its_flags_with_argparse():
    """The standalone scripts of ``benchmarks/``, ``scripts/`` and ``tools/`` (and the package's modules) parse draccus
    configs too: none imports argparse. The standalone ones are not importable as modules (``benchmarks/``'s
    import ``model_flops`` from their own folder, some set the environment at import), so instead of their
    ``--help`` this reads their source: every field of their config dataclasses has its comment, its ``--help``
    text, on the line above it, and a file with a config parses it with ``parse_config``."""
    import ast

    folders = [REPO / "benchmarks", REPO / "scripts", REPO / "tools", REPO / "lerobot_dcrl"]
    files = sorted(path for folder in folders for path in folder.rglob("*.py"))
    assert len(files) > 20, files
    for path in files:
        assert "argparse" not in _imports(path), f"{path.relative_to(REPO)} imports argparse"
    for path in (p for p in files if p.parent.name in ("benchmarks", "scripts", "tools")):
        source = path.read_text()
        lines = source.splitlines()
        dataclasses_here = [
            node for node in ast.walk(ast.parse(source)) if isinstance(node, ast.ClassDef)
            and any("dataclass" in ast.unparse(d) for d in node.decorator_list)
        ]  # fmt: skip
        configs = [c.name for c in dataclasses_here if c.name.endswith("Config")]
        if configs:
            assert "parse_config(" in source, f"{path.relative_to(REPO)}: {configs} but no parse_config"
        for config in dataclasses_here:
            for field in (n for n in config.body if isinstance(n, ast.AnnAssign)):
                above = lines[field.lineno - 2].strip()
                assert above.startswith("#") and above.lstrip("# "), (
                    f"{path.relative_to(REPO)}: {config.name}.{ast.unparse(field.target)} has no comment above it"
                )


@pytest.mark.parametrize("command", sorted(DRACCUS_COMMANDS))
def test_every_field_of_a_commands_config_is_in_its_help_with_its_comment(command, capsys):
    """The project's commands parse a draccus config: ``--help`` lists every field, each with the comment
    written above it in the dataclass (its only documentation), and their flags are in LeRobot's style."""
    from lerobot_dcrl.cli_flags import parse_config

    config_class, prog = DRACCUS_COMMANDS[command]
    with pytest.raises(SystemExit) as stop:
        parse_config(config_class, ["--help"], prog)
    assert stop.value.code == 0
    out = capsys.readouterr().out
    for flag in _leaf_flags(config_class):
        assert FLAG.match(f"--{flag}"), flag
        found = re.search(rf"^  --{re.escape(flag)} \S+\s+(.*?)\(default:", out, re.S | re.M)
        assert found and found.group(1).strip(), f"{prog} --help: --{flag} has no comment\n{out}"
