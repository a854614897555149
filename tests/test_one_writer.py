"""One writer of tables, figures and result files: every Markdown table goes through
``lerobot_dcrl.reporting.tables.markdown_table``, every PNG through ``save_figure``, every ``results/<name>``
file set through ``write_result`` (each file atomic), so that tables look alike and a kill never leaves half a
result."""

import re

from tests.scans import code_files

WRITER = "lerobot_dcrl/reporting/tables.py"
HAND_BUILT = {
    "a Markdown table rule": re.compile(r"""["'][|]?\s*---\s*[|]"""),
    "a savefig": re.compile(r"\.savefig\("),
    "a non-atomic result file": re.compile(
        r"""with_suffix\(["']\.(md|json|png)["']\)\.write_(text|bytes)\("""
    ),
}


def offenders(paths) -> list[str]:
    found = []
    for path in paths:
        for number, line in enumerate(path.read_text().splitlines(), 1):
            found += [f"{path}:{number}: {what}" for what, pattern in HAND_BUILT.items()
                      if pattern.search(line)]  # fmt: skip
    return found


def test_tables_figures_and_result_files_are_written_by_the_reporting_layer_only():
    sources = code_files(WRITER)
    assert len(sources) > 50
    assert offenders(sources) == []


def test_the_check_sees_what_it_looks_for(tmp_path):
    """Each pattern would fail the check above: a table rule, a savefig, a result written in place."""
    bad = tmp_path / "bad.py"
    bad.write_text(
        'lines = ["| a |", "| --- |"]\nfig.savefig(png)\nout.with_suffix(".md").write_text(text)\n'
    )
    assert [line.split(": ", 1)[1] for line in offenders([bad])] == list(HAND_BUILT)
