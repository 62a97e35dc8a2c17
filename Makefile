# Everything a fresh clone needs: `make run` and `make test` set up the environment themselves.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
NODE_STAMP := node_modules/.installed
SAMPLE := sample_assets/humanoid/humanoid.glb
EXAMPLE := sample_assets/humanoid/out

.PHONY: run test bench lint clean sample fuzz

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip "setuptools>=77"
	$(BIN)/pip install --quiet -e '.[meshopt,plot,dask,dev]'
	touch $(STAMP)

$(NODE_STAMP): package.json package-lock.json
	npm ci --no-audit --no-fund --silent
	touch $(NODE_STAMP)

run: $(STAMP)
	$(BIN)/skellod build $(SAMPLE) -o $(EXAMPLE)

sample: $(STAMP)
	$(BIN)/python scripts/make_humanoid.py
	$(BIN)/skellod build $(SAMPLE) -o $(EXAMPLE)

test: $(STAMP) $(NODE_STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP) $(NODE_STAMP)
	$(BIN)/python bench/run.py

fuzz: $(STAMP)
	$(BIN)/python fuzz/fuzz_read.py -max_total_time=600 -timeout=20 -rss_limit_mb=4096

lint: $(STAMP)
	$(BIN)/ruff check skellod skellod_cli tests scripts bench fuzz

clean:
	rm -rf $(VENV) node_modules build *.egg-info .pytest_cache .ruff_cache .hypothesis
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
