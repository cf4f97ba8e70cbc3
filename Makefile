# symexp: the two set-up commands of the README are `make demo` (main job) and `make test` (test suite).
PYTHON ?= python3
PIP ?= $(PYTHON) -m pip
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba_cache
export MPLCONFIGDIR ?= $(CURDIR)/.numba_cache/mpl
OUT ?= out

.PHONY: install test bench demo clean

.install.stamp: pyproject.toml
	$(PIP) install -q -e '.[test,plot]'
	@touch $@

install: .install.stamp

test: .install.stamp
	$(PYTHON) -m pytest -q

bench: .install.stamp
	for b in bench/bench_*.py; do $(PYTHON) $$b || exit 1; done

demo: .install.stamp
	@mkdir -p $(OUT)
	symexp ingest maps/arena_blocks/arena_blocks.yaml -o $(OUT)/map.npz
	symexp info $(OUT)/map.npz
	symexp synth $(OUT)/map.npz --robot configs/robots/r1_unicycle.yaml --target 5.0,5.6,0.4,1.0 \
		--start 0.5,0.5,1.57 -o $(OUT)/R1.npz --json
	symexp verify $(OUT)/R1.npz --map $(OUT)/map.npz

clean:
	rm -rf $(OUT) .install.stamp .numba_cache .pytest_cache
