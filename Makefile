# Quick start: `make demo` and `make test` set themselves up in .venv.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The official Foxglove WebSocket client (npm) that tests/test_foxglove.py drives the server with.
NODE_CLIENT := tests/foxglove_client
NODE_STAMP := $(NODE_CLIENT)/node_modules/.installed

NIPPLEJS ?= 1.0.4

.PHONY: demo test lint bench clean venv node-client vendor-nipplejs

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

$(NODE_STAMP): $(NODE_CLIENT)/package.json $(NODE_CLIENT)/package-lock.json
	@if command -v npm >/dev/null 2>&1; then \
		npm ci --prefix $(NODE_CLIENT) --cache .cache/npm --no-audit --no-fund --silent && touch $(NODE_STAMP); \
	else echo "warning: npm not found: the Foxglove client tests will be skipped (apt-get install nodejs npm)"; fi

node-client: $(NODE_STAMP)

demo: $(STAMP)
	$(BIN)/hexapod demo --out demo

test: $(STAMP) node-client
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/lint-imports

bench: $(STAMP) node-client
	$(BIN)/python benchmarks/run.py --out benchmarks/results.json

# The phone page's joystick, from the npm registry, unchanged (see src/hexapod/bridges/web/static/vendor/README.txt).
vendor-nipplejs:
	tmp=$$(mktemp -d) && cd $$tmp && npm pack --silent nipplejs@$(NIPPLEJS) >/dev/null && tar xzf nipplejs-$(NIPPLEJS).tgz \
	  && cp package/dist/index.js $(CURDIR)/src/hexapod/bridges/web/static/vendor/nipplejs.js && rm -rf $$tmp
	sha256sum src/hexapod/bridges/web/static/vendor/nipplejs.js

clean:
	rm -rf $(VENV) demo build src/*.egg-info .pytest_cache .cache $(NODE_CLIENT)/node_modules
