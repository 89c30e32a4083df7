# GRIP platform. `make run` and `make test` each install first when needed.
VENV := .venv
PY := $(VENV)/bin/python
GRIP := $(VENV)/bin/grip
STAMP := $(VENV)/.installed

.PHONY: install test run lint format clean

$(STAMP): pyproject.toml scripts/install.sh
	./scripts/install.sh

install:
	./scripts/install.sh

test: $(STAMP)
	$(PY) -m pytest -q tests

run: $(STAMP)
	$(GRIP) serve --with-worker

lint: $(STAMP)
	$(VENV)/bin/ruff check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

clean:
	rm -rf var .pytest_cache .ruff_cache
