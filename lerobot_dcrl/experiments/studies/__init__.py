"""The studies: every measurement that writes ``results/<name>.{json,md,png}``, each in one shape.

- ``main`` parses the study's draccus config (its flags and their comments: ``--help``) and runs it: its stages
  through ``experiments.suite.Setting`` or ``experiments.stages`` (cached, resumable, locked), its evaluations
  through the protocol (per-episode outcomes), its cells pooled into rows (``evaluation.results``) and its claims
  decided by THE RULE (``evaluation.paired``), into one stored report (a JSON-able dict);
- ``markdown(report) -> str`` renders the report's Markdown from the report alone, and ``figure(report, png) ->
  Path`` (where the study has one) its PNG, so a committed result re-renders exactly from its JSON
  (``tests/test_studies.py``);
- ``reporting.tables.write_result`` writes the three files, each atomically.

Claims are registered (``results/preregistered/<name>.json``) and committed before the run that tests them.
"""
