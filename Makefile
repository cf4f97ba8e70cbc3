# symexp: the two set-up commands of the README are `make demo` (main job) and `make test` (test suite).
PYTHON ?= python3
PIP ?= $(PYTHON) -m pip
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba_cache
export MPLCONFIGDIR ?= $(CURDIR)/.numba_cache/mpl
OUT ?= out
SYMEXP ?= $(PYTHON) -m symexp_cli

.PHONY: install test bench demo clean

.install.stamp: pyproject.toml
	$(PIP) install -q -e '.[test,plot,cluster,ros]'
	@touch $@

install: .install.stamp

test: .install.stamp
	$(PYTHON) -m pytest -q

bench: .install.stamp
	for b in bench/bench_*.py; do $(PYTHON) $$b || exit 1; done

demo: .install.stamp
	$(SYMEXP) simulate maps/arena_rooms/arena_rooms.yaml --team configs/teams/paper3.yaml --planner symbolic \
		--seed 0 -o $(OUT)/episode --overwrite --json
	$(SYMEXP) report $(OUT)/episode -o $(OUT)/report

clean:
	rm -rf $(OUT) .install.stamp .numba_cache .pytest_cache
