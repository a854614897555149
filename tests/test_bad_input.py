"""The bad-input table (docs/bad-input.md) is true: its command-line rows run as written and print their one
line with exit code 2; every other row names a test that exists."""

import re
import shlex
from pathlib import Path

import pytest

from tests.cli import run_forked

REPO = Path(__file__).resolve().parent.parent
TABLE = REPO / "docs" / "bad-input.md"


def _rows() -> list[tuple[str, str, str]]:
    rows = []
    for line in TABLE.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[2] not in ("test", "---"):
            rows.append((cells[0], cells[1], cells[2]))
    return rows


def _substitute(arg: str, places: dict[str, str]) -> str:
    """``R`` or ``--x=R`` -> the path standing for ``R``."""
    key, eq, value = arg.rpartition("=")
    if eq and value in places:
        return f"{key}={places[value]}"
    return places.get(arg, arg)


def _first_code(cell: str) -> str:
    return re.search(r"`([^`]*)`", cell).group(1)


def test_every_row_names_a_test_that_exists():
    rows = _rows()
    assert len(rows) >= 30
    source = "\n".join(p.read_text() for p in (REPO / "tests").glob("test_*.py"))
    missing = [test for *_, test in rows if test != "cli" and f"def {test}(" not in source]
    assert not missing, f"{TABLE.name} names tests that do not exist: {missing}"


@pytest.mark.slow
def test_the_command_line_rows_print_one_line_and_exit_2(tmp_path):
    (tmp_path / "empty").mkdir()
    cli = [(_first_code(given), _first_code(seen)) for given, seen, test in _rows() if test == "cli"]
    assert len(cli) >= 10

    commands, expectations = [], []
    for index, (command, expected) in enumerate(cli):
        places = {"R": str(tmp_path / f"out{index}"), "D": str(tmp_path / "empty")}
        commands.append([_substitute(a, places) for a in shlex.split(command)])
        expectations.append((command, expected.replace(" D ", f" {places['D']} ")))
    results = [(*e, r) for e, r in zip(expectations, run_forked(commands, cwd=REPO), strict=True)]
    for command, expected, result in results:
        last = result.stderr.strip().splitlines()[-1] if result.stderr.strip() else ""
        assert result.returncode == 2, f"{command}: rc {result.returncode}\n{result.stderr[-2000:]}"
        assert "Traceback" not in result.stderr, f"{command} printed a traceback"
        assert last.startswith(expected.split("...")[0].rstrip()), f"{command}:\n{last}\n!= {expected}"
    assert not any(p.name.startswith("out") for p in tmp_path.iterdir())  # refused before writing anything


@pytest.mark.parametrize("prog", ["lerobot-dcrl-export"])
def test_a_bug_keeps_its_traceback(prog, monkeypatch, capsys):
    """Only the project's own checks become one line: an error raised elsewhere (here, by a library) does not."""
    from lerobot_dcrl.cli_errors import one_line_errors

    with pytest.raises(ValueError, match="invalid literal"), one_line_errors(prog):
        int("not a number")
    with pytest.raises(SystemExit) as stop, one_line_errors(prog):
        from lerobot_dcrl.envs.configs import check_n_demos

        check_n_demos(9)
    assert stop.value.code == 2
    assert capsys.readouterr().err == f"{prog}: error: n_demos must be between 0 and 5, got 9\n"


def test_a_damaged_checkpoint_names_its_weights_file(tmp_path, capsys):
    """A truncated ``model.safetensors`` (a copy that stopped) is refused naming the file, in one line on the
    command line; the intact copy loads."""
    import shutil

    from lerobot_dcrl.cli_errors import one_line_errors
    from lerobot_dcrl.modeling_dcrl import DcrlPolicy

    checkpoint = shutil.copytree(REPO / "pretrained" / "dcrl_maze_cpu", tmp_path / "checkpoint")
    DcrlPolicy.from_pretrained(checkpoint)  # the intact copy loads
    weights = checkpoint / "model.safetensors"
    for size in (weights.stat().st_size // 2, 5):
        with weights.open("r+b") as file:
            file.truncate(size)
        with pytest.raises(ValueError, match=f"cannot read the weights {re.escape(str(weights))}.*damaged"):
            DcrlPolicy.from_pretrained(checkpoint)
    with pytest.raises(SystemExit) as stop, one_line_errors("lerobot-eval"):
        DcrlPolicy.from_pretrained(checkpoint)
    assert stop.value.code == 2
    assert (
        capsys.readouterr().err.strip().startswith(f"lerobot-eval: error: cannot read the weights {weights}")
    )


def test_a_fold_named_twice_is_refused():
    from lerobot_dcrl.experiments.studies.few_shot_heldout import FewShotHeldoutConfig

    with pytest.raises(ValueError, match=r"--folds names fold\(s\) \[1\] more than once"):
        FewShotHeldoutConfig(folds=[1, 1])
    assert FewShotHeldoutConfig(folds=[1, 2]).folds == [1, 2]


def test_every_n_is_checked_against_the_dataset_before_the_first_episode(
    exported_root, tmp_path, monkeypatch
):
    """``--n_demos='[1,3]'`` with 2 demonstrations a task fails at once, naming the task, and evaluates nothing
    (it used to fail only after finishing n = 1)."""
    from lerobot_dcrl.evaluation import protocol

    evaluated = []
    monkeypatch.setattr(protocol, "evaluate_task", lambda *args, **kwargs: evaluated.append(args))
    checkpoint = REPO / "pretrained" / "dcbc_mt_metaworld_fold1_heldout_cpu"
    flags = ["--env.type=dcrl_metaworld", "--env.task=reach-v3", f"--env.demo_root={exported_root}",
             "--env.render_frames=false", "--n_demos=[1,3]", f"--output_dir={tmp_path / 'out'}"]  # fmt: skip
    with pytest.raises(
        ValueError, match=r"task 'reach-v3' has 2 demonstration\(s\) in the dataset, fewer than n_demos=3"
    ):
        protocol.run_protocol(protocol.protocol_config(checkpoint, flags))
    assert not evaluated and not (tmp_path / "out" / protocol.RESULTS_FILE).exists()


@pytest.mark.slow
def test_a_truncated_dataset_file_is_named_in_one_line(exported_root, tmp_path):
    """``lerobot-train --policy.type=dcrl`` on a dataset whose parquet file was cut short: one line naming the
    file and exit code 2, instead of two ``datasets`` tracebacks."""
    import shutil
    import subprocess

    from tests.cli import BIN

    root = tmp_path / "dataset"
    shutil.copytree(exported_root, root)
    (data,) = sorted((root / "data").rglob("*.parquet"))[:1]
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    done = subprocess.run(
        [BIN / "lerobot-train", "--policy.type=dcrl", "--policy.device=cpu", "--policy.push_to_hub=false",
         "--dataset.repo_id=local/dcrl_metaworld", f"--dataset.root={root}", "--steps=2", "--batch_size=2",
         "--num_workers=0", "--env_eval_freq=0", f"--output_dir={tmp_path / 'out'}"],
        capture_output=True, text=True, timeout=600, env={**__import__("os").environ, "HF_HUB_OFFLINE": "1"},
    )  # fmt: skip
    last = done.stderr.strip().splitlines()[-1]
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr[-3000:]
    assert (
        last.startswith(f"lerobot-train: error: cannot read the dataset file {data} (") and "damaged" in last
    )
