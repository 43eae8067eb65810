# make demo / make test / make bench: each bootstraps .venv and the system library itself.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test bench bench-grasp lint clean syslibs

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[all,dev]'
	touch $(STAMP)

# Open3D needs libusb-1.0 to import; install it when missing (root), else say what to run.
syslibs:
	@if ! ldconfig -p | grep -q 'libusb-1.0.so.0'; then \
	  if [ "$$(id -u)" = "0" ]; then \
	    echo "installing libusb-1.0-0 (needed by Open3D)"; \
	    (apt-get update -qq && apt-get install -y -qq libusb-1.0-0) >/dev/null; \
	  else \
	    echo "Open3D needs libusb-1.0: run 'sudo apt-get install libusb-1.0-0', then retry"; exit 1; \
	  fi; \
	fi

demo: $(STAMP) syslibs
	$(VENV)/bin/fgplan demo --out out/demo

# one pytest worker per core (pytest-xdist), handed one test at a time, the long ones first
test: $(STAMP) syslibs
	$(PY) -m pytest -q -n auto --dist load --maxschedchunk 1 -m "not benchmark"

bench: $(STAMP) syslibs
	mkdir -p out
	$(PY) -m pytest -q tests/test_benchmarks.py tests/test_bench_replan.py tests/test_bench_perception.py tests/test_bench_smooth.py tests/test_bench_inverse.py tests/test_bench_risk.py tests/test_bench_sensing.py -s --benchmark-only --benchmark-columns=min,median,max,rounds \
	  --benchmark-sort=name --benchmark-json=out/benchmarks.json
	$(PY) -m factorgraph_planner.evaluation.bench_table out/benchmarks.json

# the grasp benchmark (40 single-object and 20 clutter scenes executed in PyBullet, with the learned
# scorer and with the analytic baseline): about an hour on 2 cores
bench-grasp: $(STAMP) syslibs
	$(PY) -m factorgraph_planner.evaluation.grasp_scenes

lint: $(STAMP)
	$(VENV)/bin/ruff check factorgraph_planner factors tests examples

clean:
	rm -rf $(VENV) out .pytest_cache .benchmarks
