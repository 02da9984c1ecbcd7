# The README's commands. Each target creates .venv and installs what it needs.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
HOST ?= 127.0.0.1
PORT ?= 8000

.PHONY: run test lint fmt bench browser node-deps clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/modescope serve --host $(HOST) --port $(PORT)

# Debian's chromium for the browser tests (no browser download is possible here).
browser:
	@command -v chromium >/dev/null 2>&1 || { $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq chromium >/dev/null; }

# The TypeScript MCAP reader that checks our files independently.
# Reinstalled whenever the lockfile changes (a tree installed before a new package was
# added would otherwise keep its old node_modules).
node-deps: tests/node/node_modules/.lock-stamp

tests/node/node_modules/.lock-stamp: tests/node/package-lock.json tests/node/package.json
	cd tests/node && npm ci --no-audit --no-fund --silent
	@touch $@

lint: $(STAMP)
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

fmt: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

test: $(STAMP) browser node-deps lint
	$(VENV)/bin/pytest

bench: $(STAMP)
	$(PY) bench/run_all.py

clean:
	rm -rf $(VENV) tests/node/node_modules
