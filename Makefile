# GRIP platform. `make run` and `make test` each install first when needed.
VENV := .venv
PY := $(VENV)/bin/python
GRIP := $(VENV)/bin/grip
STAMP := $(VENV)/.installed

.PHONY: install test run lint format clean web web-test

# the dashboard (web/): npm ci when the lock changed, a build when a source is newer than it
WEB_SRC := $(shell find web/src web/public -type f 2>/dev/null) web/index.html \
	web/package.json web/tsconfig.json web/vite.config.ts
WEB_DEPS := web/node_modules/.package-lock.json

$(STAMP): pyproject.toml scripts/install.sh
	./scripts/install.sh

install:
	./scripts/install.sh

$(WEB_DEPS): web/package-lock.json
	cd web && npm ci --no-audit --no-fund

web/dist/index.html: $(WEB_DEPS) $(WEB_SRC)
	cd web && npm run build

web: web/dist/index.html

web-test: $(WEB_DEPS)
	cd web && npm test

test: $(STAMP) web web-test
	$(PY) -m pytest -q tests

run: $(STAMP) web
	$(GRIP) serve --with-worker

lint: $(STAMP)
	$(VENV)/bin/ruff check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

clean:
	rm -rf var .pytest_cache .ruff_cache
