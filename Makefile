# Two commands for a newcomer:  `make demo` (the main job) and `make test` (the suite).
# Both create .venv on first use.  A GPU user picks a CUDA build of torch with e.g.
#   make test TORCH_SPEC="torch==2.13.0" PIP_EXTRA="--index-url https://download.pytorch.org/whl/cu128"
PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
PIP_EXTRA ?=
BIN := $(VENV)/bin
STAMP := $(VENV)/.hdiff-installed
export MLFLOW_DISABLE_TELEMETRY ?= true

.PHONY: test test-fast demo lint bench clean-venv

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --disable-pip-version-check "$(TORCH_SPEC)" $(PIP_EXTRA)
	$(BIN)/pip install -q --disable-pip-version-check -e ".[dev]"
	@touch $@

lint: $(STAMP)
	$(BIN)/ruff check .

test: lint
	$(BIN)/pytest

test-fast: lint   # the inner loop: everything but the end-to-end modules (tests/conftest.py)
	$(BIN)/pytest -m "not slow"

demo: $(STAMP)
	$(BIN)/hdiff-demo

bench: $(STAMP)
	$(BIN)/hdiff-bench prior

clean-venv:
	rm -rf $(VENV)
