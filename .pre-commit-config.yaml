# The checks tests/test_lint.py runs, before each commit: `pip install pre-commit` and
# `pre-commit install`. They use the project's own (pinned) ruff and mypy from the active
# environment (`pip install -e ".[test]"`), so a hook and the test suite cannot disagree.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: python -m ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: python -m ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy
        entry: python -m mypy nhms_env detectors validation benchmarks tests _nhms_launcher.py
        language: system
        pass_filenames: false
        types_or: [python, pyi]
