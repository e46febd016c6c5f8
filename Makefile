# The two commands of the README: `make demo` and `make test`. Each sets up .venv first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install constraints demo test lint bench screenshots clean

# torch is pinned to the CPU wheel (2.13.0) before anything else can pull a CUDA build; every other
# installed package at the version of constraints.txt, the set the suite last passed on (pip's
# isolated build of the editable install, hatchling, is not constrained).
$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[dev,ray]' -c constraints.txt
	touch $(STAMP)

install: $(STAMP)

# Move constraints.txt to the newest releases that pyproject.toml admits (torch stays 2.13.0);
# run `make test` before committing it.
constraints: $(STAMP)
	$(BIN)/python -m pip install --quiet --upgrade --upgrade-strategy eager -e '.[dev,ray]' \
		torch==2.13.0
	{ sed -n '1,3p' constraints.txt; $(BIN)/python -m pip freeze --exclude-editable | \
		grep -v '^torch=='; } > constraints.txt.new && mv constraints.txt.new constraints.txt

# The demo's campaign is its own output: each run starts a new one.
demo: $(STAMP)
	rm -rf demo_campaign
	$(BIN)/ordirl demo --campaign demo_campaign

test: $(STAMP)
	$(BIN)/python -m pytest

# The README's pictures (docs/images/): a fresh demo campaign's recording in the real Rerun viewer,
# headless on a software Vulkan (apt-get install -y mesa-vulkan-drivers).
screenshots: $(STAMP)
	tmp=$$(mktemp -d) && trap 'rm -rf "$$tmp"' EXIT && \
	$(BIN)/ordirl demo --campaign "$$tmp/campaign" && \
	$(BIN)/python -m ordirl_batch.view.screenshots --recording "$$tmp/campaign/ordirl.rrd" \
		--out docs/images

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	for b in ingest fit propose robot_campaign paper_iv_a paper_iv_b paper_iv_c paper_iv_d; do \
		$(BIN)/python benchmarks/$$b.py || exit 1; done

clean:
	rm -rf $(VENV) demo_campaign
