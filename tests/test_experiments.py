"""The paper's experiments at the smoke scale, through the real `lerobot-dcrl-experiment` command (real exports,
lerobot-train, lerobot-dcrl-rl, REPTILE, fine-tuning and LeRobot's eval loop), and the report built on them."""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_dcrl.demos.dataset import PROVENANCE_FILE
from lerobot_dcrl.envs.metaworld_tasks import fold_test_tasks
from lerobot_dcrl.experiments import analysis, stages
from lerobot_dcrl.experiments.cli import main as experiment_main
from lerobot_dcrl.experiments.cli import setting_for
from lerobot_dcrl.experiments.suite import CONTINUOUS_ACTIONS_ONLY, EXPERIMENTS
from lerobot_dcrl.lerobot_compat import TRACKER
from lerobot_dcrl.rl.checkpoint import UpdateMetrics, append_metrics

pytestmark = pytest.mark.xdist_group("experiments")  # one worker builds and reads experiments_root

METAWORLD = "metaworld_fold1_smoke"
MAZE = "maze_smoke"


@pytest.fixture(scope="module")
def work_root(experiments_root):
    """Every experiment on Meta-World fold 1, and the mazes' few-shot and no-demonstration ones (smoke)."""
    return experiments_root


def _results(root, setting: str, experiment: str) -> dict:
    return json.loads((root / setting / "results" / f"{experiment}.json").read_text())


@pytest.mark.slow
def test_every_experiment_writes_protocol_results_for_its_test_tasks(work_root):
    test_tasks = fold_test_tasks(1)[:2]  # the smoke scale's two, of two families
    for experiment in EXPERIMENTS:
        results = _results(work_root, METAWORLD, experiment)
        assert results["test_tasks"] == test_tasks and len(results["train_tasks"]) == 2
        for entry in results["results"].values():
            for n, summary in entry["protocol"]["per_n"].items():
                assert set(summary["per_task"]) == set(test_tasks), (experiment, n)
                success = summary["across_tasks"]["success"]["mean_of_means"]
                per_task = [t["success"]["mean"] for t in summary["per_task"].values()]
                assert success == pytest.approx(sum(per_task) / len(per_task))  # the mean of the tasks' means
    few = _results(work_root, METAWORLD, "few_shot")["results"]
    assert set(few) == {"dcrl", "dcbc_mt", "dcbc_reptile"}
    assert all(set(entry["protocol"]["per_n"]) == {"1", "2"} for entry in few.values())
    assert few["dcrl"]["frames"]["rl_frames"] >= 64  # the RL stage ran its budget
    no_demo = _results(work_root, MAZE, "no_demonstration")["results"]["no_demonstration"]
    assert set(no_demo["protocol"]["per_n"]) == {"0"}


@pytest.mark.slow
def test_the_no_demonstration_policy_is_trained_without_demonstrations(work_root):
    for name in ("no_demonstration_bc", "no_demonstration"):
        config = (
            work_root
            / METAWORLD
            / "train"
            / name
            / "checkpoints"
            / "last"
            / "pretrained_model"
            / "config.json"
        )
        assert json.loads(config.read_text())["max_demos"] == 0


@pytest.mark.slow
def test_finetuning_stops_under_its_threshold_or_at_its_cap(work_root):
    records = sorted((work_root / METAWORLD / "finetune").glob("*/k1/reach-v3/finetune.json"))
    assert [p.parts[-4] for p in records] == ["dcbc_mt", "dcbc_reptile", "dcrl"]  # every method fine-tuned
    for finetuned in records:
        record = json.loads(finetuned.read_text())
        assert record["k"] == 1 and record["threshold"] == 0.05
        losses = record["losses"]
        assert all(loss >= record["threshold"] for loss in losses[:-1])
        assert record["reached_threshold"] == (losses[-1] < record["threshold"])
        assert record["updates"] == len(losses) - record["reached_threshold"] <= 3


@pytest.mark.slow
def test_variants_change_what_the_policy_sees(work_root):
    shifted = _results(work_root, METAWORLD, "domain_shift")["results"]["shifted"]
    noisy = _results(work_root, METAWORLD, "suboptimal")["results"]["1.0"]
    assert set(shifted["demonstrators"]) == set(noisy["demonstrators"]) == set(fold_test_tasks(1)[:2])
    provenance = json.loads(
        (work_root / METAWORLD / "data" / "shifted" / "meta" / "dcrl_provenance.json").read_text()
    )
    assert provenance["settings"]["action_scale"] == 0.5 and provenance["settings"]["action_delay"] == 3
    state_only = json.loads(
        (work_root / METAWORLD / "data" / "state_only" / "meta" / "dcrl_provenance.json").read_text()
    )
    assert state_only["demo_content"] == "state"


@pytest.mark.slow
def test_a_rerun_reruns_nothing(work_root):
    """A second run of every experiment trains, exports and evaluates nothing: no checkpoint, dataset, stage log or
    evaluation (``protocol.json``, written in process) is written again; only the experiments' summaries under
    ``results/`` are."""

    def written() -> dict:
        return {p: p.stat().st_mtime_ns for p in (work_root / METAWORLD).rglob("*")
                if p.is_file() and "results" not in p.relative_to(work_root / METAWORLD).parts[:1]}  # fmt: skip

    before = written()
    assert [p for p in before if p.name == "protocol.json"] and [
        p for p in before if p.suffix == ".safetensors"
    ]
    experiment_main(
        ["run", "all", "--benchmark=metaworld", "--fold=1", "--scale=smoke", f"--work_root={work_root}"]
    )
    after = written()
    assert {p for p in after if after[p] != before.get(p)} == set()


@pytest.mark.slow
def test_the_report_has_every_figure_and_the_comparison_table(work_root, tmp_path):
    out = tmp_path / "report"
    demos_matter = tmp_path / "results" / "demos_matter.md"
    demos_matter.parent.mkdir()
    demos_matter.write_text("# Do the policies read the task from their demonstrations?\n")
    claim = {
        "id": "maze_dcrl_test_own3_beats_other3",
        "registered": False,
        "claim": "maze dcrl, test mazes: own n=3 beats other n=3",
        "p_value": 0.004,
        "verdict": "holds",
    }
    demos_matter.with_suffix(".json").write_text(json.dumps({"claims": [claim]}))
    experiment_main(["report", f"--work_dirs=[{work_root / METAWORLD},{work_root / MAZE}]", "--out", str(out),
                     f"--demos_matter={demos_matter}"])  # fmt: skip
    text = (out / "report.md").read_text()
    assert "[demos_matter.md](../results/demos_matter.md)" in text  # linked, relative to the report
    assert f"| {claim['claim']} | exact McNemar test, paired episodes | 0.004 | holds |" in text  # its claims
    assert "| solved at first step | success 95% CI |" in text  # the floor beside each figure
    figures = ["few_shot_tasks", "over_n", "finetuning_tasks", "sigma", "n_train_tasks", "tsne"]
    expected = [f"{METAWORLD}_{name}.png" for name in figures]
    expected += [f"{MAZE}_{name}.png" for name in ("few_shot_tasks", "over_n", "tsne", "attention")]
    for name in expected:
        assert (out / "figures" / name).stat().st_size > 5000, name
        assert f"(figures/{name})" in text
    assert "| Meta-World few-shot, 1 demonstration: success (DCRL) | 48% |" in text
    tuned = _results(work_root, METAWORLD, "finetuning")["results"]
    assert set(tuned) == {"dcrl", "dcbc_mt", "dcbc_reptile"}  # the smoke scale fine-tunes every method
    for method, entry in tuned.items():
        updates = entry["protocol"]["per_n"]["1"]["updates"]["reach-v3"]
        assert f"- {method}, k = 1: reach-v3 {updates}" in text
    row = next(line for line in text.splitlines() if line.startswith("| Navigation no-demonstration policy"))
    no_demo = _results(work_root, MAZE, "no_demonstration")["results"]["no_demonstration"]["protocol"]
    ours = no_demo["per_n"]["0"]["across_tasks"]["success"]["mean_of_means"]
    assert (
        f"| 71% | {ours:.0%} (1 setting(s)) | smoke |" in row
    )  # the paper's figure, then ours (the maze run)
    for heading in ("Few-shot imitation", "fine-tuning", "Demonstration dropout", "Domain-shifted",
                    "Suboptimal demonstrators", "Number of training tasks", "No history", "State-only"):  # fmt: skip
        assert heading in text
    # measured again once the work directories are gone: --relink rewrites the claims, keeps every section
    remeasured = {**claim, "p_value": 0.5, "verdict": "unresolved"}
    demos_matter.with_suffix(".json").write_text(json.dumps({"claims": [remeasured]}))
    experiment_main(["report", "--relink=true", "--out", str(out), f"--demos_matter={demos_matter}"])
    relinked = (out / "report.md").read_text()
    assert f"| {claim['claim']} | exact McNemar test, paired episodes | 0.5 | unresolved |" in relinked
    assert "| 0.004 | holds |" not in relinked
    sections = text[text.index("## Against the paper") :]
    assert relinked.endswith(sections)


@pytest.mark.slow
def test_attention_received_sums_to_the_attending_steps(work_root):
    """Each query's weights sum to one, so a demonstration's steps receive, over a temporal layer's heads,
    heads x its length in all; at each time step, the demonstrations receive heads x those still running."""
    from lerobot_dcrl.demos.dataset import DemonstrationBank
    from lerobot_dcrl.modeling_dcrl import DcrlPolicy

    checkpoint = work_root / MAZE / "train" / "dcrl" / "checkpoints" / "last" / "pretrained_model"
    policy = DcrlPolicy.from_pretrained(checkpoint).eval()
    bank = DemonstrationBank.from_dataset("local/dcrl_maze", work_root / MAZE / "data" / "plain")
    _, (collection,) = analysis.sample_collections(bank, bank.tasks[:1], 1, 3, policy.config.demo_max_len)
    received = analysis.attention_received(policy, collection)
    heads = policy.config.n_heads
    lengths = collection.lengths
    np.testing.assert_allclose(received["temporal"].sum(axis=1), heads * lengths, rtol=1e-4)
    running = (np.arange(collection.demos.shape[1])[None, :] < lengths[:, None]).sum(axis=0)
    np.testing.assert_allclose(received["cross_demonstration"].sum(axis=0), heads * running, rtol=1e-4)
    assert not received["temporal"][:, lengths.max() :].any()
    learned = analysis.embeddings(policy, [collection])
    assert learned.shape == (1, policy.config.hidden_dim)
    assert not np.allclose(learned, analysis.embeddings(analysis.untrained_twin(policy), [collection]))
    assert torch.equal(torch.from_numpy(learned), torch.from_numpy(analysis.embeddings(policy, [collection])))


def test_bad_settings_are_clear_errors(tmp_path, capsys):
    with pytest.raises(ValueError, match=r"need --fold 1\.\.10"):
        setting_for("metaworld", None, "smoke", tmp_path, "cpu")
    with pytest.raises(ValueError, match="one split"):
        setting_for("maze", 3, "smoke", tmp_path, "cpu")
    assert setting_for("metaworld", 3, "smoke", tmp_path, "cpu").bench.split(3) == ("fold3-train", "fold3")
    assert setting_for("maze", None, "smoke", tmp_path, "cpu").bench.split(None) == ("train", "test")
    with pytest.raises(ValueError, match="unknown scale 'huge'"):
        setting_for("maze", None, "huge", tmp_path, "cpu")
    for argv, message in (
        (
            ["run", CONTINUOUS_ACTIONS_ONLY[0], "--benchmark=maze", f"--work_root={tmp_path}"],
            "continuous actions",
        ),
        (["report", f"--work_dirs=[{tmp_path}]", "--out", str(tmp_path / "r")], "no results under"),
        (["run", "bogus"], "run needs the experiment first"),
        (["run", "few_shot", "--fold=x"], "`fold`"),
    ):
        with pytest.raises(SystemExit) as stop:  # the command line: one line, exit code 2
            experiment_main(argv)
        assert stop.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith("lerobot-dcrl-experiment: error: ") and message in err and err.count("\n") == 1


@pytest.mark.slow
def test_demos_matter_rows_claims_and_figure(work_root, tmp_path):
    """The demonstration conditions on the few-shot checkpoints (cached: only evaluations run here)."""
    from lerobot_dcrl.experiments.studies import demos_matter

    results = tmp_path / "demos_matter"
    demos_matter.main(["--scale=smoke", "--fold=1", f"--work_root={work_root}", f"--results={results}"])
    report = json.loads(results.with_suffix(".json").read_text())
    keys = {"benchmark", "policy", "split", "demos", "n", "episodes", "success", "success_ci95", "return",
            "discounted_return"}  # fmt: skip
    assert all(keys <= set(row) for row in report["rows"]) and len(report["commit"]) == 40
    conditions = {(r["benchmark"], r["policy"], r["split"], r["demos"]) for r in report["rows"]}
    assert ("maze", "dcrl", "train", "other") in conditions and (
        "maze",
        "no_demo",
        "test",
        "none",
    ) in conditions
    assert ("metaworld", "dcbc_mt", "train", "own") in conditions
    assert not any(r["policy"] == "no_demo" and r["demos"] != "none" for r in report["rows"])
    assert {r["n"] for r in report["rows"] if r["demos"] == "own"} == {1, 2}  # the smoke scale's n
    assert all(r["episodes"] >= 2 and r["success_ci95"][0] <= r["success"] <= r["success_ci95"][1]
               for r in report["rows"])  # fmt: skip
    markdown = results.with_suffix(".md").read_text()
    assert (
        "| maze | dcrl | train | other | 2 |" in markdown and "not measured" in markdown
    )  # a 1-maze test split
    assert results.with_suffix(".png").stat().st_size > 10_000
    partial = tmp_path / "partial"  # a run stopped midway: what the cache holds, nothing trained or evaluated
    demos_matter.main(
        [
            "--scale=smoke",
            "--fold=1",
            f"--work_root={work_root}",
            f"--results={partial}",
            "--cached_only=true",
        ]
    )
    cached = json.loads(partial.with_suffix(".json").read_text())
    assert "partial" not in cached and cached["rows"] == report["rows"]  # every condition is in the cache
    _publish_the_metaworld_checkpoint(work_root, results.with_suffix(".json"), tmp_path / "pretrained" / "mw")


@pytest.mark.slow
def test_demos_matter_evaluates_given_checkpoints_only(work_root, tmp_path):
    """``--checkpoints``: the committed maze DCRL checkpoint under every condition, on both splits, in caches of
    its own (the trained stage's are not taken for it), nothing trained; the claims of the maze's other
    policies read ``not measured``."""
    from lerobot_dcrl.experiments.studies import demos_matter

    committed = Path(__file__).resolve().parent.parent / "pretrained" / "dcrl_maze_cpu"
    trained = sorted((work_root / MAZE / "train").rglob("*"))
    results = tmp_path / "given"
    demos_matter.main(["--scale=smoke", "--benchmarks=[maze]", f"--work_root={work_root}", f"--results={results}",
                       f"--checkpoints={{maze/dcrl: {committed}}}"])  # fmt: skip
    assert sorted((work_root / MAZE / "train").rglob("*")) == trained  # no stage trained
    report = json.loads(results.with_suffix(".json").read_text())
    assert {(r["policy"], r["split"]) for r in report["rows"]} == {("dcrl", "train"), ("dcrl", "test")}
    assert {r["demos"] for r in report["rows"]} == {"none", "own", "other"}
    assert (
        work_root / MAZE / "eval" / "demos_matter" / "dcrl@dcrl_maze_cpu" / "test" / "other_unrelated"
    ).is_dir()
    verdicts = {c["id"]: c["verdict"] for c in report["claims"]}
    assert verdicts["maze_dcbc_mt_test_own3_beats_other3"] == "not measured"
    assert report["checkpoints"] == {"maze/dcrl": str(committed)}
    # how a given checkpoint was trained is on its card, not the scale's budgets: none are written, and
    # publishing from this result is refused in one line
    assert "bc" not in report["budgets"]["maze"] and report["budgets"]["maze"]["condition_episodes"] == 2
    from lerobot_dcrl.experiments import pretrained

    with pytest.raises(ValueError, match="does not say how they were trained"):
        pretrained.publish(committed, tmp_path / "published", report, "maze", "dcrl", None)


def _publish_the_metaworld_checkpoint(work_root: Path, results: Path, out: Path) -> None:
    """``lerobot_dcrl.experiments.pretrained``: the checkpoint's files and a card with its measured rows; an
    existing output is kept unless ``--overwrite=true``."""
    from lerobot_dcrl.experiments import pretrained
    from lerobot_dcrl.modeling_dcrl import DcrlPolicy

    checkpoint = work_root / METAWORLD / "train" / "dcrl_bc" / "checkpoints" / "last" / "pretrained_model"
    argv = [f"--policy.path={checkpoint}", "--benchmark=metaworld", "--fold=1", "--policy.name=dcbc_mt",
            f"--results={results}", f"--output_dir={out}"]  # fmt: skip
    pretrained.main(argv)
    card = (out / "README.md").read_text()
    rows = [
        r
        for r in json.loads(results.read_text())["rows"]
        if r["policy"] == "dcbc_mt" and r["benchmark"] == "metaworld"
    ]
    assert "## Measured" in card and card.count("| fold 1's training tasks |") == len(rows) > 0
    assert "behaviour cloning 4 steps at batch 4" in card  # the smoke scale's budget
    policy = DcrlPolicy.from_pretrained(out)
    original = DcrlPolicy.from_pretrained(checkpoint)
    assert all(
        torch.equal(a, b)
        for a, b in zip(policy.state_dict().values(), original.state_dict().values(), strict=True)
    )
    (out / "mine.txt").write_text("the user's")
    with pytest.raises(SystemExit) as stop:
        pretrained.main(argv)
    assert stop.value.code == 2 and (out / "mine.txt").is_file()
    pretrained.main([*argv, "--overwrite=true"])
    assert not (out / "mine.txt").exists() and (out / "README.md").is_file()


def test_demos_matter_resumes_a_stopped_no_demonstration_run(tmp_path, monkeypatch):
    """A no-demonstration RL run stopped after its first checkpoint (``checkpoints/last`` exists, ``done`` does
    not) is resumed before its evaluations, not evaluated as if trained."""
    from lerobot_dcrl.experiments.studies import demos_matter

    s = setting_for("maze", None, "smoke", tmp_path, "cpu")
    for data in ("plain", "plain_train"):  # the exports, cached
        (s.work / "data" / data / "meta").mkdir(parents=True)
        (s.work / "data" / data / "meta" / "info.json").write_text("{}")
        (s.work / "data" / data / PROVENANCE_FILE).write_text(
            json.dumps({"tasks": {"MAP01": {}}, "policy_inputs": {}})
        )
    for stage in ("dcrl_bc", "dcrl", "no_demonstration_bc"):  # finished stages
        (s.work / "train" / stage).mkdir(parents=True)
        (s.work / "train" / stage / "done").write_text("")
    stopped = s.work / "train" / "no_demonstration"
    (stopped / "checkpoints" / "last" / "pretrained_model").mkdir(parents=True)
    required = [f.name for f in dataclasses.fields(UpdateMetrics) if f.default is dataclasses.MISSING]
    for stage in ("dcrl", "no_demonstration"):  # the RL stages' logs (the stopped one's first update)
        append_metrics(
            s.work / "train" / stage, UpdateMetrics(**{**dict.fromkeys(required, 0), "frames": 64})
        )
    commands, evaluated = [], []
    monkeypatch.setattr(stages, "run", lambda command, log: commands.append([str(c) for c in command]))
    monkeypatch.setattr(demos_matter, "evaluate_conditions", lambda *args: evaluated.append(args[1]) or [])
    demos_matter.benchmark_rows(s)
    (rl,) = commands  # the stopped stage only
    assert rl[0].endswith("lerobot-dcrl-rl") and "--resume=true" in rl and f"--output_dir={stopped}" in rl
    assert (stopped / "done").is_file() and evaluated[-2:] == ["no_demo", "no_demo"]


def test_tracking_flags_reach_every_training_stage(tmp_path, monkeypatch):
    """``lerobot-dcrl-experiment run ... --trackio.enable=true`` (LeRobot 0.7; ``--wandb.*`` on 0.6.1) hands the
    tracking flags to lerobot-train and lerobot-dcrl-rl instead of turning tracking off; anything else unknown is
    refused."""
    from lerobot_dcrl.experiments import cli

    commands = []

    def fake_run(command, log):  # records the stage's command; makes the output dir it would have made
        commands.append([str(c) for c in command])
        out = next(c.split("=", 1)[1] for c in commands[-1] if c.startswith("--output_dir="))
        Path(out).mkdir(parents=True, exist_ok=True)

    monkeypatch.setattr(stages, "run", fake_run)
    monkeypatch.setattr(
        cli,
        "run_experiment",
        lambda name, s: s.bc("x", tmp_path) and s.rl("y", tmp_path, tmp_path, ["MAP01"]),
    )
    on, project = f"--{TRACKER}.enable=true", f"--{TRACKER}.project=dcrl"
    cli.main(["run", "few_shot", "--benchmark", "maze", "--work_root", str(tmp_path), on, project])
    train, rl = commands
    assert on in train and project in train and f"--{TRACKER}.enable=false" not in train
    assert on in rl and project in rl
    commands.clear()
    cli.main(["run", "few_shot", "--benchmark", "maze", "--work_root", str(tmp_path / "off")])
    train, rl = commands  # off unless asked (lerobot-train 0.7 would track by default)
    assert f"--{TRACKER}.enable=false" in train and f"--{TRACKER}.enable=false" in rl
    with pytest.raises(SystemExit):
        cli.main(["run", "few_shot", "--benchmark", "maze", "--bogus=1"])


def test_the_cpu_scales_rl_stage_runs_the_fixed_recipe():
    """The experiments' RL stage at the cpu scale passes the recipe of docs/rl.md (round 2 of results/rl_vs_bc:
    the actor's warm-up at its own rate, the constant BC term, log std -2) to lerobot-dcrl-rl, which parses it
    into its PPO settings, and those are lerobot-dcrl-rl's defaults (what a user gets without a flag); smoke
    keeps the paper's PPO (Table 2's, spelt out: a scale never rests on the defaults)."""
    import draccus

    from lerobot_dcrl.envs.benchmarks import METAWORLD
    from lerobot_dcrl.experiments.scales import get_scale
    from lerobot_dcrl.rl.configuration_rl import TABLE_2_FLAGS, PPOConfig

    def ppo_flags(scale: str, **recipe) -> list[str]:
        budget = dataclasses.replace(get_scale(scale).rl, **recipe)
        flags = stages.rl_flags(METAWORLD, Path("start"), Path("data"), ["reach-v3"], Path("out"), budget)
        return [f.replace("--ppo.", "--", 1) for f in flags if f.startswith("--ppo.")]

    ppo = draccus.parse(PPOConfig, args=ppo_flags("cpu"))
    assert (ppo.actor_warmup_updates, ppo.bc_coef, ppo.bc_coef_decay, ppo.target_kl) == (8, 2.0, 1.0, 0.02)
    assert (ppo.actor_learning_rate, ppo.learning_rate, ppo.initial_log_std) == (
        1e-5,
        1e-4,
        -2.0,
    )  # round 2's
    assert ppo == PPOConfig()  # the defaults are the recipe
    critic_rate = draccus.parse(PPOConfig, args=ppo_flags("cpu", actor_learning_rate=None))
    assert critic_rate.actor_learning_rate == critic_rate.learning_rate == 1e-4
    smoke = draccus.parse(PPOConfig, args=ppo_flags("smoke"))
    smoke_recipe = (
        smoke.actor_warmup_updates,
        smoke.bc_coef,
        smoke.bc_coef_decay,
        smoke.value_warmup_updates,
    )
    assert smoke_recipe == (0, 0, 1, 0)
    table_2 = draccus.parse(PPOConfig, args=[f.replace("--ppo.", "--", 1) for f in TABLE_2_FLAGS])
    assert (table_2.learning_rate, table_2.actor_learning_rate, table_2.target_kl, table_2.bc_coef) == (
        3e-4,
        None,
        None,
        0,
    )


@pytest.mark.slow
def test_a_stage_shows_its_tools_progress_bar_and_fails_with_its_log(tmp_path, capsys):
    from lerobot_dcrl.experiments.stages import last_progress, run

    log = tmp_path / "stage.log"
    bar = "from tqdm import tqdm\nfor _ in tqdm(range(3), desc='training'): pass"
    run(
        [sys.executable, "-c", bar], log, poll_s=5
    )  # the one poll is at the start: only the last update can show it
    assert "training: 100%|" in last_progress(log) and "3/3" in last_progress(log)
    crafted = tmp_path / "crafted.log"  # a log line written right after a redraw, on the same line
    crafted.write_text("rl:   0%|          | 0/64 [00:00<?, ?frame/s]INFO 12:00 starting workers\n")
    assert last_progress(crafted) == "rl:   0%|          | 0/64 [00:00<?, ?frame/s]"
    status = capsys.readouterr().err  # the status line: the stage's tool, its log, the tool's own bar
    assert f"(log: {log})" in status and "training:" in status
    with pytest.raises(RuntimeError, match=r"failed \(exit 3\); see .*stage\.log"):
        run([sys.executable, "-c", "import sys; print('the end of the log'); sys.exit(3)"], log, poll_s=0.1)


@pytest.mark.slow
def test_a_stage_run_twice_at_once_refuses_the_second(tmp_path):
    """lerobot-train has no lock: the stage holds ``<out>.lock`` so that a second run of the same stage (another
    lane, a script started twice) refuses at once, before it trains or deletes anything of the first's."""
    from lerobot_dcrl.envs.benchmarks import METAWORLD
    from tests.cli import lock_held_elsewhere

    out = tmp_path / "train" / "dcrl_bc"
    (out / "checkpoints").mkdir(parents=True)
    (out / "checkpoints" / "mine").write_text("the first run's")
    budget = stages.BCBudget(steps=4, batch_size=4, save_freq=4)
    with (
        lock_held_elsewhere(out.with_name("dcrl_bc.lock")),
        pytest.raises(RuntimeError, match="in use by another"),
    ):
        stages.behaviour_cloning(METAWORLD, tmp_path / "no_dataset_needed", out, budget, "cpu")
    assert (out / "checkpoints" / "mine").read_text() == "the first run's"


def test_the_ten_fold_lanes_share_every_bc_stage_once():
    """tools/ten_fold_bc_lanes.py: lanes A and B together train each registered BC stage exactly once (every new
    fold's DCBC+MT and no-demonstration BC, folds 1-3's second seed and no-demonstration BC, the budget
    continuation of folds 2 and 3), A taking every other one, each fold's DCBC+MT first."""
    from tests.cli import load_tool

    lanes = load_tool("ten_fold_bc_lanes")
    a, b = (lanes.jobs(lanes.LanesConfig(lane=lane)) for lane in ("A", "B"))
    together = {(k, name) for k, name, _ in a + b}
    assert len(together) == len(a) + len(b) and abs(len(a) - len(b)) <= 1
    assert together == {(k, "dcrl_bc") for k in range(4, 11)} | {(k, "no_demonstration_bc") for k in range(1, 11)} \
        | {(k, "dcrl_bc_seed2000") for k in (1, 2, 3)} | {(k, "dcbc_mt_budget") for k in (2, 3)}  # fmt: skip
    assert [k for k, name, _ in a[:4]] == [4, 6, 8, 10] and [k for k, _, _ in b[:3]] == [5, 7, 9]
    with pytest.raises(ValueError, match="budget_folds"):
        lanes.LanesConfig(budget_folds=[2, 2])


def test_an_rl_stage_of_another_recipe_is_refused_not_reused(tmp_path, monkeypatch):
    """A scale's RL recipe that changed since its stage was trained: the cached stage (done, or resumable) is
    refused in one line naming the settings that differ, before anything runs; the same recipe reuses it, and a
    setting the checkpoint predates counts as its default."""
    from lerobot_dcrl.experiments.scales import get_scale
    from lerobot_dcrl.rl.configuration_rl import RL_CONFIG_NAME

    s = setting_for("metaworld", 1, "smoke", tmp_path, "cpu")
    out = s.work / "train" / "dcrl"
    stored = out / "checkpoints" / "last" / stages.PRETRAINED
    stored.mkdir(parents=True)
    budget = get_scale("smoke").rl
    flags = stages.rl_flags(s.bench, tmp_path / "bc", tmp_path / "data", ["reach-v3"], out, budget)
    ppo = dict(f.removeprefix("--ppo.").split("=", 1) for f in flags if f.startswith("--ppo."))
    typed = {k: None if v == "null" else float(v) for k, v in ppo.items()}
    # a checkpoint older than these settings: they count as Table 2's (PPOConfig's defaults today, 1e-5 and 8,
    # would have it refused)
    for predated in ("actor_learning_rate", "actor_warmup_updates"):
        del typed[predated]
    (stored / RL_CONFIG_NAME).write_text(json.dumps({"ppo": typed}))
    (out / "done").write_text("")
    ran = []
    monkeypatch.setattr(stages, "run", lambda *a, **k: ran.append(a))
    assert (
        stages.reinforcement_learning(s.bench, tmp_path / "bc", tmp_path / "data", ["reach-v3"], out, budget)
        == stored
    )
    newer = dataclasses.replace(budget, learning_rate=budget.learning_rate / 2)
    with pytest.raises(ValueError, match=r"another RL recipe: learning_rate=5e-05 \(trained: 0.0001\)"):
        stages.reinforcement_learning(s.bench, tmp_path / "bc", tmp_path / "data", ["reach-v3"], out, newer)
    (out / "done").unlink()  # a stopped stage would be resumed: the same check first
    with pytest.raises(
        ValueError, match=r"actor_learning_rate=1e-5 \(trained: 0.0001\)"
    ):  # None: the critic's
        stages.reinforcement_learning(s.bench, tmp_path / "bc", tmp_path / "data", ["reach-v3"], out, budget,
                                      "--ppo.actor_learning_rate=1e-5")  # fmt: skip
    assert ran == []
    (out / "done").write_text("")  # the rate an actor rate of None stands for is the same recipe (round 1's)
    stages.reinforcement_learning(s.bench, tmp_path / "bc", tmp_path / "data", ["reach-v3"], out, budget,
                                  "--ppo.actor_learning_rate=0.0001")  # fmt: skip
    assert ran == []


def test_the_cpu_scales_rl_stages_and_cells_carry_its_recipes_name(tmp_path):
    """At the cpu scale the RL stages and the RL policies' cells are named after the scale's recipe (round 2's):
    fold 1's DCRL and no-demonstration RL of the held-out experiment ARE round 2's arms (the same directories,
    so the same checkpoints and cells), and no stage or cell of round 1's plain-named recipe is taken for them;
    BC stages and the BC policies' cells keep their names; smoke's recipe has no name."""
    from lerobot_dcrl.experiments.studies.rl_vs_bc import ROUNDS

    s = setting_for("metaworld", 1, "cpu", tmp_path, "cpu")
    assert [s.rl_recipe_name(n) for n in ("dcrl", "no_demonstration")] == list(ROUNDS["2"].stages.values())
    assert [s.cells_name(p) for p in ("dcrl", "no_demo")] == list(ROUNDS["2"].cells.values())
    assert [s.cells_name(p) for p in ("dcbc_mt", "no_demo_bc")] == ["dcbc_mt", "no_demo_bc"]
    assert set(ROUNDS["1"].stages.values()).isdisjoint(
        {s.rl_recipe_name(n) for n in ("dcrl", "no_demonstration")}
    )
    smoke = setting_for("metaworld", 1, "smoke", tmp_path, "cpu")
    assert (smoke.rl_recipe_name("dcrl"), smoke.cells_name("no_demo")) == ("dcrl", "no_demo")


def test_round_1s_flags_still_give_the_recipe_its_arm_b_was_trained_with():
    """Round 1 of results/rl_vs_bc ran the cpu scale's recipe of 2026-12-23; now that the scale runs round 2's,
    round 1's own flags (the later of a flag wins) must still give every PPO setting its arm B was trained with
    (its committed result's ``budgets.arm_b_ppo``), so that its result re-renders (the recipe check passes)."""
    import draccus

    from lerobot_dcrl.experiments.scales import get_scale
    from lerobot_dcrl.experiments.studies.rl_vs_bc import ROUNDS
    from lerobot_dcrl.rl.configuration_rl import PPOConfig

    repo = Path(__file__).resolve().parent.parent
    s = setting_for("metaworld", 1, "cpu", Path("unused"), "cpu")
    for rnd in (
        "1",
        "2",
    ):  # each result records its arm B's settings, read from its checkpoint (stages.trained_ppo)
        trained = {
            "ppo": json.loads((repo / ROUNDS[rnd].results.with_suffix(".json")).read_text())["budgets"][
                "arm_b_ppo"
            ]
        }
        flags = stages.rl_flags(s.bench, Path("start"), Path("data"), ["reach-v3"], Path("out"), get_scale("cpu").rl,
                                *ROUNDS[rnd].options(s))  # fmt: skip
        parsed = draccus.parse(
            PPOConfig, args=[f.replace("--ppo.", "--", 1) for f in flags if f.startswith("--ppo.")]
        )
        ppo = {**dataclasses.asdict(PPOConfig()), **trained["ppo"]}
        assert {k: v for k, v in dataclasses.asdict(parsed).items() if k != "actor_learning_rate"} == {
            k: v for k, v in ppo.items() if k != "actor_learning_rate"
        }, rnd
        assert parsed.actor_learning_rate in (ppo["actor_learning_rate"], ppo["learning_rate"]), rnd
