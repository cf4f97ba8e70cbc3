# symexp: the two set-up commands of the README are `make demo` (main job) and `make test` (test suite).
# Both create and use the project's own virtual environment .venv/ (python3 -m venv), so they work with a
# distribution python3 ("externally managed", Debian/Ubuntu: apt install python3-venv), pyenv or conda.
PYTHON ?= python3
VENV ?= .venv
VPY := $(VENV)/bin/python
# An environment variable set to the empty string counts as unset (make's ?= would keep the empty value).
ifeq ($(strip $(NUMBA_CACHE_DIR)),)
export NUMBA_CACHE_DIR := $(CURDIR)/.numba_cache
endif
ifeq ($(strip $(MPLCONFIGDIR)),)
export MPLCONFIGDIR := $(CURDIR)/.numba_cache/mpl
endif
OUT ?= out
SYMEXP ?= $(VPY) -m symexp_cli

.PHONY: install test check-long bench demo clean
.DEFAULT_GOAL := install

$(VPY):
	$(PYTHON) -m venv $(VENV) || { echo "make: '$(PYTHON) -m venv' failed: install venv (Debian/Ubuntu: apt install python3-venv) or set PYTHON=/path/to/python3.10+" >&2; exit 1; }

$(VENV)/.install.stamp: pyproject.toml | $(VPY)
	$(VPY) -m pip install -q -e '.[test,plot,cluster,ros]'
	@touch $@

# The synthesis kernels compiled ahead of time into the installed package (`symexp warmup`), so that a first
# run is not a cold one; redone when a source changes (a no-op unless a kernel did). Without a C compiler runs
# use numba's cache, with the same results, so a failed warm-up does not stop make.
WARMUP := $(VENV)/.warmup.stamp
$(WARMUP): $(VENV)/.install.stamp $(wildcard symexp_cli/*.py symexp_cli/*/*.py)
	$(SYMEXP) warmup -q || echo "make: symexp warmup failed (see above); runs use numba's cache" >&2
	@touch $@

install: $(WARMUP)

test: $(WARMUP)
	$(VPY) -m pytest -q -n 2

# The long statistical runs that `make test` deselects (pyproject.toml's `long` marker).
check-long: $(WARMUP)
	$(VPY) -m pytest -q -m long

bench: $(WARMUP)
	for b in bench/bench_*.py; do $(VPY) $$b || exit 1; done

demo: $(WARMUP)
	$(SYMEXP) simulate maps/arena_rooms/arena_rooms.yaml --team configs/teams/demo3.yaml --planner symbolic \
		--seed 0 -o $(OUT)/episode --overwrite --json
	$(SYMEXP) animate $(OUT)/episode -o $(OUT)/episode/episode.gif --overwrite
	$(SYMEXP) report $(OUT)/episode -o $(OUT)/report --overwrite
	$(SYMEXP) export $(OUT)/episode -o $(OUT)/episode.mcap --overwrite

clean:
	rm -rf $(OUT) .install.stamp $(VENV)/.install.stamp $(VENV)/.warmup.stamp .numba_cache .pytest_cache \
		symexp_cli/aot_kernels
