# One entry point for a new user: `make test` sets everything up and runs the suite; `make demo` runs the main job.
SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := help

VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.iail-setup-stamp
# uv installs the same pinned set as pip (checked against requirements.lock) about four times faster: the CUDA build
# of torch that PyPI serves is several GB, and pip unpacks it serially.
UV_VERSION := 0.13.14
# The stamp holds a hash of every file that decides what gets installed, so a second `make test` installs nothing.
# compileall: these machines set PYTHONDONTWRITEBYTECODE=1, so without .pyc files written at set-up every process
# compiles every module it imports from source again (importing the quickstart's modules: 23.5 s against 10.0 s).
# uv's --compile-bytecode does the same but only when it installs something; an unchanged venv would miss it.
DEPS_HASH = $(shell cat pyproject.toml requirements.lock Makefile | sha256sum | cut -c1-16)

export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1
export HF_DATASETS_OFFLINE := 1
export TOKENIZERS_PARALLELISM := false
export MPLBACKEND := Agg

.PHONY: help setup test demo bench lint eval lock

help:
	@echo "make setup   create .venv with Python 3.12 and install the pinned dependencies (idempotent)"
	@echo "make test    set up, then run the whole test suite"
	@echo "make demo    set up, then run the project's main job"
	@echo "make bench   set up, then run the benchmarks under bench/"
	@echo "make lint    ruff over the code"

# Python 3.12 is required by lerobot 0.6.1 and is often not the default python3: try python3.12 on PATH, then pyenv.
define find_python312
for cand in "$${PYTHON312:-}" python3.12 "$$(command -v pyenv >/dev/null && pyenv root)/versions/3.12"*/bin/python3.12 \
            /usr/local/bin/python3.12 /usr/bin/python3.12; do \
  [ -n "$$cand" ] || continue; \
  for ver in "" $$(command -v pyenv >/dev/null && pyenv versions --bare 2>/dev/null | grep -E '^3\.12' || true); do \
    if PYENV_VERSION="$${ver:-$${PYENV_VERSION:-}}" "$$cand" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' 2>/dev/null; then \
      PYENV_VERSION="$${ver:-$${PYENV_VERSION:-}}" "$$cand" -c 'import sys; print(sys.executable)'; exit 0; fi; \
  done; \
done; echo "no Python 3.12 found: install it (pyenv install 3.12) or set PYTHON312=/path/to/python3.12" >&2; exit 1
endef

setup:
	@if [ -f $(STAMP) ] && [ "$$(cat $(STAMP))" = "$(DEPS_HASH)" ]; then \
	  echo "set-up is current ($(VENV), dependencies unchanged)"; \
	else \
	  if [ ! -x $(PY) ]; then py312=$$($(find_python312)); echo "creating $(VENV) with $$py312"; "$$py312" -m venv $(VENV); fi; \
	  $(PY) -m pip install --quiet --disable-pip-version-check "uv==$(UV_VERSION)"; \
	  $(VENV)/bin/uv pip install --python $(PY) --quiet -c requirements.lock -e '.[dev]'; \
	  $(PY) -m compileall -q -j 0 "$$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')" \
	    iail_data iail_models cli bench tests > /dev/null; \
	  echo "$(DEPS_HASH)" > $(STAMP); \
	  echo "set-up done: $$($(PY) --version) in $(VENV)"; \
	fi

test: setup
	$(PY) -m pytest -q

demo: setup
	$(VENV)/bin/iail quickstart

bench: setup
	$(PY) bench/run.py

# The full protocols: the team world's on the quickstart's bundle, then the two agent-to-agent worlds from scratch over
# the paper's three training seeds (`iail protocol`; one seed took 27 min for monitoring, 11 for picking, on 2 cores).
eval: setup
	$(VENV)/bin/iail eval all --model models:/iail-intention@production --out $${IAIL_HOME:-$$HOME/.cache/iail}/reports/eval
	$(VENV)/bin/iail protocol monitoring --seeds 3
	$(VENV)/bin/iail protocol picking --seeds 3

lint: setup
	$(VENV)/bin/ruff check iail_data iail_models cli tests bench
	$(VENV)/bin/ruff format --check iail_data iail_models cli tests bench

# Re-pin after changing pyproject.toml: resolves in a scratch venv and writes requirements.lock.
lock:
	$(VENV)/bin/uv pip freeze --python $(PY) --exclude-editable | grep -v '^uv==' > requirements.lock
