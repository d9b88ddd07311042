# The same checks as .ci/run: `pip install pre-commit && pre-commit install`.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: ruff check --fix
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format
        entry: ruff format
        language: system
        types: [python]
      - id: mypy
        name: mypy (strict on cams/config, cams/net, cams/planning)
        entry: mypy
        language: system
        types: [python]
        pass_filenames: false
