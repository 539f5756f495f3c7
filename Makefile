# The two commands: `make demo` and `make test`. Both set up .venv themselves when needed.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.setup-stamp
# The browser viewer (web/): node_modules from the lock file, then web/dist (rebuilt when a source changes).
WEB_STAMP := web/node_modules/.setup-stamp
WEB_SOURCES := $(shell find web/src web/index.html web/vite.config.ts web/tsconfig.json -type f 2>/dev/null)

.PHONY: setup demo test lint typecheck unit web-test chromium bench-statics bench-datagen proto clean

setup: $(STAMP) web/dist/index.html chromium

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) on PATH"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[bench,peer,datagen,trainer,inference,sim,dev]"
	touch $(STAMP)

$(WEB_STAMP): web/package-lock.json
	npm ci --prefix web
	touch $(WEB_STAMP)

web/dist/index.html: $(WEB_STAMP) $(WEB_SOURCES)
	npm run --prefix web build

# The e2e tests drive Debian's chromium (no browser downloads); CI runs as root.
chromium:
	@command -v chromium >/dev/null || (apt-get update && apt-get install -y chromium)

demo: setup
	$(BIN)/neckhead demo

lint: setup
	$(BIN)/ruff check services tests scripts
	$(BIN)/lint-imports

typecheck: setup
	$(BIN)/mypy

unit: setup
	$(BIN)/python -m pytest -q

# The viewer's unit tests (vitest), the generated TypeScript current with proto/, and `buf lint` of proto/.
web-test: $(WEB_STAMP)
	npm run --prefix web test
	npm run --prefix web proto:check
	npm run --prefix web lint:proto

test: lint typecheck web-test unit

bench-statics: setup
	mkdir -p out
	$(BIN)/neckhead bench statics --out out/statics.json
	$(BIN)/neckhead bench statics --out out/statics-neck6d.json --mjcf ../shared/reference-models/neck6d/neck6d.xml \
		--head-body skull --base-body spine --head-range-deg 20 --vs-opensim

bench-datagen: setup
	mkdir -p out
	$(BIN)/neckhead bench datagen --out out/datagen.json

# Regenerate the Python protobuf code of proto/neckhead/v1/sim.proto (committed; a unit test checks it is current).
proto: setup
	$(BIN)/python scripts/gen_proto.py

clean:
	rm -rf $(VENV) out .mypy_cache .ruff_cache .pytest_cache web/node_modules web/dist
