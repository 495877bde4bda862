# HumanModel developer entry points. Every target creates .venv on first use and
# installs the pinned packages from scripts/requirements-*.txt into it.
PYTHON ?= python3
VENV   := .venv
VPY    := $(VENV)/bin/python
DEV_STAMP   := $(VENV)/.dev-installed
BENCH_STAMP := $(VENV)/.bench-installed

.PHONY: test test-core demo bench template extension validate clean

$(VPY):
	$(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip

$(DEV_STAMP): scripts/requirements-dev.txt | $(VPY)
	$(VPY) -m pip install --quiet -r scripts/requirements-dev.txt
	touch $@

$(BENCH_STAMP): scripts/requirements-bench.txt $(DEV_STAMP)
	$(VPY) -m pip install --quiet -r scripts/requirements-bench.txt
	touch $@

## Run the whole test suite (pure core and Blender layer through the bpy wheel).
test: $(DEV_STAMP)
	$(VPY) -m pytest -q --import-mode=importlib tests

## Only the pure core tests (they block bpy imports themselves).
test-core: $(DEV_STAMP)
	$(VPY) -m pytest -q --import-mode=importlib tests/core

## Run the main job on the committed sample capture into out/demo/.
demo: $(DEV_STAMP)
	$(VPY) scripts/demo.py --out out/demo

## Benchmark every stage that exists; writes out/bench/bench.json and bench.md.
## `make bench ONLY=corners` runs one section.
bench: $(BENCH_STAMP)
	$(VPY) scripts/bench.py --out out/bench $(if $(ONLY),--only $(ONLY))

## Rebuild templates/human_template.blend and .npz from MakeHuman's CC0 assets.
template: $(DEV_STAMP)
	$(VPY) scripts/build_template.py

## Download the bundled wheels and build the extension zips into dist/.
extension: $(DEV_STAMP)
	$(VPY) scripts/build_extension.py

validate: $(DEV_STAMP)
	$(VPY) scripts/build_extension.py --validate-only

clean:
	rm -rf out dist build .pytest_cache
