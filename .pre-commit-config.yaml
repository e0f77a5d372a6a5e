# The checks `.ci/run` runs, before each commit: `.venv/bin/pre-commit install` once, or run
# them by hand with `.venv/bin/pre-commit run --all-files`. Local hooks on the project's own
# venv (`pip install -e '.[dev]'`): no hook repository is fetched, the versions are the ones
# pyproject.toml pins, and each hook checks the whole tree the way `.ci/run` does.
minimum_pre_commit_version: "3.5.0"
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check exohil drives sim_bus tests tools
        language: system
        pass_filenames: false
        types_or: [python, pyi, toml]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check exohil drives sim_bus tests tools
        language: system
        pass_filenames: false
        types_or: [python, pyi, toml]
      - id: mypy
        name: mypy (strict)
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        types_or: [python, pyi, toml]
