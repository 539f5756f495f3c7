# The two commands: `make demo` and `make test`. Both set up .venv themselves when needed.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.setup-stamp

.PHONY: setup demo test lint typecheck unit bench-statics bench-datagen proto clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) on PATH"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[bench,peer,datagen,trainer,inference,sim,dev]"
	touch $(STAMP)

demo: setup
	$(BIN)/neckhead demo

lint: setup
	$(BIN)/ruff check services tests
	$(BIN)/lint-imports

typecheck: setup
	$(BIN)/mypy

unit: setup
	$(BIN)/python -m pytest -q

test: lint typecheck unit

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
	rm -rf $(VENV) out .mypy_cache .ruff_cache .pytest_cache
