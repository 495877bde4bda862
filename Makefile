# HumanModel developer entry points. Every target creates .venv on first use and
# installs the pinned packages from scripts/requirements-*.txt into it.
PYTHON ?= python3
VENV   := .venv
VPY    := $(VENV)/bin/python
DEV_STAMP   := $(VENV)/.dev-installed
BENCH_STAMP := $(VENV)/.bench-installed

# The second Blender: bpy 5.2 LTS needs Python 3.13 (and brings numpy 2). `make test`
# runs the suite on it too whenever a Python 3.13 is found, on PATH or under pyenv
# (override with `make test PYTHON313=/path/to/python3.13`, or PYTHON313= to skip).
PY313_CANDIDATES := python3.13 $(wildcard $(HOME)/.pyenv/versions/3.13*/bin/python3.13 \
                    $(PYENV_ROOT)/versions/3.13*/bin/python3.13 /usr/local/bin/python3.13 /usr/bin/python3.13)
ifeq ($(origin PYTHON313),undefined)
PYTHON313 := $(firstword $(foreach py,$(PY313_CANDIDATES),$(shell $(py) -c \
             'import sys; print(sys.executable if sys.version_info[:2] == (3, 13) else "")' 2>/dev/null)))
endif
VENV313   := .venv313
VPY313    := $(VENV313)/bin/python
DEV313_STAMP := $(VENV313)/.dev-installed
SUITE_PYTHONS = $(VPY) $(if $(PYTHON313),$(VPY313))

.PHONY: test test-core demo bench template extension validate clean

$(VPY):
	$(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip

$(DEV_STAMP): scripts/requirements-dev.txt | $(VPY)
	@echo "Installing Blender 4.5 LTS as a Python module (bpy, a large download) and the pinned packages into $(VENV): a few minutes the first time"
	$(VPY) -m pip install --quiet -r scripts/requirements-dev.txt
	touch $@

$(VPY313):
	$(PYTHON313) -m venv $(VENV313)
	$(VPY313) -m pip install --quiet --upgrade pip

$(DEV313_STAMP): scripts/requirements-dev-py313.txt | $(VPY313)
	@echo "Installing Blender 5.2 LTS as a Python module (bpy, a large download) and the pinned packages into $(VENV313): a few minutes the first time"
	$(VPY313) -m pip install --quiet -r scripts/requirements-dev-py313.txt
	touch $@

$(BENCH_STAMP): scripts/requirements-bench.txt $(DEV_STAMP)
	@echo "Installing the benchmark's packages into $(VENV)"
	$(VPY) -m pip install --quiet -r scripts/requirements-bench.txt
	touch $@

## Run the whole test suite (pure core and Blender layer through the bpy wheel) on
## Blender 4.5 LTS (.venv) and, when Python 3.13 is found, on Blender 5.2 LTS (.venv313).
## The last line is the combined count; the exit status fails if either run fails.
## `make test TESTS=tests/core/test_x.py` runs a part of it on both.
TESTS ?= tests
test: $(DEV_STAMP) $(if $(PYTHON313),$(DEV313_STAMP))
	@$(if $(PYTHON313),,echo "[test] no Python 3.13 found: the Blender 5.2 LTS run is skipped")
	@$(VPY) scripts/test_blenders.py $(SUITE_PYTHONS) -- $(TESTS)

## Only the pure core tests (they block bpy imports themselves), on both Pythons.
test-core: $(DEV_STAMP) $(if $(PYTHON313),$(DEV313_STAMP))
	@$(VPY) scripts/test_blenders.py $(SUITE_PYTHONS) -- tests/core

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
