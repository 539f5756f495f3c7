# The two commands: `make demo` and `make test`. Both set up .venv themselves when needed.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.setup-stamp
# The browser viewer (web/): node_modules from the lock file, then web/dist (rebuilt when a source changes).
WEB_STAMP := web/node_modules/.setup-stamp
WEB_SOURCES := $(shell find web/src web/console web/index.html web/vite.config.ts web/tsconfig.json -type f 2>/dev/null)

.PHONY: setup demo test lint typecheck unit integration generated web-test chromium nginx proto clean \
	bench bench-statics bench-datagen bench-train bench-sim bench-api bench-stream bench-console bench-tone bench-eyes

setup: $(STAMP) web/dist/index.html chromium nginx

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) on PATH"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[bench,peer,datagen,trainer,inference,sim,console,s3,dev]"
	touch $(STAMP)

$(WEB_STAMP): web/package-lock.json
	npm ci --prefix web
	touch $(WEB_STAMP)

web/dist/index.html: $(WEB_STAMP) $(WEB_SOURCES)
	npm run --prefix web build

# The e2e tests drive Debian's chromium (no browser downloads); CI runs as root.
chromium:
	@command -v chromium >/dev/null || (apt-get update && apt-get install -y chromium)

# `neckhead up` puts the stack behind Debian's nginx (run unprivileged with a generated config; sbin may be off PATH).
nginx:
	@command -v nginx >/dev/null || test -x /usr/sbin/nginx || (apt-get update && apt-get install -y nginx-light)

demo: setup
	$(BIN)/neckhead demo

lint: setup
	$(BIN)/ruff check services tests scripts
	$(BIN)/ruff format --check services tests scripts
	$(BIN)/lint-imports

# mypy: the package and scripts/ strict (pyproject.toml), the tests non-strict (tests/mypy.ini).
typecheck: setup
	$(BIN)/mypy
	$(BIN)/mypy scripts
	$(BIN)/mypy --config-file tests/mypy.ini

# `make unit`: the unit tests only (fast); `make test`: everything, integration and the browser included.
unit: setup
	$(BIN)/python -m pytest -q tests/unit tests/bench

integration: setup
	$(BIN)/python -m pytest -q tests/integration tests/e2e

# Committed generated files match their generators: the scenario library and the Python protobuf code.
generated: setup
	$(BIN)/python scripts/gen_scenarios.py --check > /dev/null
	$(BIN)/python scripts/gen_proto.py --check

# The viewer's unit tests (vitest), the generated TypeScript current with proto/, and `buf lint` of proto/.
web-test: $(WEB_STAMP)
	npm run --prefix web test
	npm run --prefix web proto:check
	npm run --prefix web lint:proto

# The suite on PYTEST_WORKERS pytest-xdist workers (a file, or the browser tests' group, to a worker, heaviest first:
# tests/conftest.py); PYTEST_WORKERS=0 runs it in one process.
PYTEST_WORKERS ?= 2
test: lint typecheck generated web-test
	$(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadgroup --no-loadscope-reorder --durations=30

# Benchmarks (JSON + PNG in out/). Each needs what its line names; `make bench` runs those that need nothing trained.
bench: bench-statics bench-datagen bench-stream bench-console bench-tone bench-eyes

bench-statics: setup
	mkdir -p out
	$(BIN)/neckhead bench statics --out out/statics.json
	$(BIN)/neckhead bench statics --out out/statics-neck6d.json --mjcf ../shared/reference-models/neck6d/neck6d.xml \
		--head-body skull --base-body spine --head-range-deg 20 --vs-opensim

bench-datagen: setup
	mkdir -p out
	$(BIN)/neckhead bench datagen --out out/datagen.json

# The paper's Fig. 4 and a trained model's static accuracy (DATA: a dataset, MODEL: a run directory).
DATA ?= out/demo-data
MODEL ?= out/demo-run
bench-train: setup
	mkdir -p out
	$(BIN)/neckhead bench train --data $(DATA) --model $(MODEL) --out out/train.json

# Every scenario x every controller (SDA: an SdA run, aggregated or not; STATE and SHALLOW optional runs).
SDA ?= out/demo-run
bench-sim: setup
	mkdir -p out
	$(BIN)/neckhead bench sim --sda $(SDA) $(if $(STATE),--state $(STATE)) $(if $(SHALLOW),--shallow $(SHALLOW)) \
		--out out/sim.json

# The inference API under load (API_MODEL: a registry name in out/registry), median of 5 runs.
API_MODEL ?= sda-tiny
bench-api: setup
	mkdir -p out
	$(BIN)/neckhead bench api --model $(API_MODEL) --repeat 5 --out out/bench-api.json

bench-stream: setup
	mkdir -p out
	$(BIN)/neckhead bench stream --out out/stream.json

bench-console: setup
	mkdir -p out
	$(BIN)/neckhead bench console --out out/console.json

# A standard push on the skull at muscle tone 0 / 0.5 / 1 with the oracle + reflex (issue 16 §2).
bench-tone: setup
	mkdir -p out/bench
	$(BIN)/neckhead bench tone --out out/bench/tone.json

# The eyes (issue 15 §2): main sequence, pursuit gain and lag, gaze error with the oracle (nothing trained).
bench-eyes: setup
	mkdir -p out/bench
	$(BIN)/neckhead bench eyes --out out/bench/eyes.json

# Regenerate the Python protobuf code of proto/neckhead/v1/sim.proto (committed; a unit test checks it is current).
proto: setup
	$(BIN)/python scripts/gen_proto.py

clean:
	rm -rf $(VENV) out .mypy_cache .ruff_cache .pytest_cache web/node_modules web/dist
