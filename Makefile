SHELL=/bin/bash
LINT_PATHS=sb3_acer/ tests/ scripts/

pytest:
	python -m pytest tests/ -n 2 --timeout 600 -q

mutation:
	python scripts/mutation_check.py

pytest-slow:
	python -m pytest tests/ -m slow -q

type:
	mypy sb3_acer/

lint:
	ruff check ${LINT_PATHS} --output-format=full
	black --check ${LINT_PATHS}

format:
	ruff check ${LINT_PATHS} --select I --fix
	black ${LINT_PATHS}

commit-checks: format type lint

.PHONY: pytest pytest-slow mutation type lint format commit-checks
