# pre-commit hooks: pip install -e ".[test]" pre-commit && pre-commit install
#
# ruff runs as the project pins it (ruff==0.17.7 in pyproject.toml's `test` extra), the
# same binary CI runs. These are local hooks (language: system, the ruff on PATH)
# rather than astral-sh/ruff-pre-commit, because a ruff-pre-commit tag for 0.17.7 could
# not be confirmed; with the test extra installed, the version is the pinned one. When
# the pin changes, change it in pyproject.toml only.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --fix --force-exclude
        language: system
        types_or: [python, pyi, jupyter]
        require_serial: true
      - id: ruff-format
        name: ruff format
        # Markdown too: CI checks the code blocks of README.md and docs/.
        entry: ruff format --force-exclude
        language: system
        types_or: [python, pyi, jupyter, markdown]
        require_serial: true
