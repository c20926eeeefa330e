# circumnav_ros: `make demo`, `make test`, `make bench` work on a fresh machine with only
# Python 3.11 and pip: each runs `setup` first (a .venv with pinned wheels; quick when done).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

# DDS stays on loopback for every process started from here (tests, demo, benchmarks).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 57
export MPLBACKEND := Agg
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: setup demo test bench lint clean

setup: $(STAMP)

$(STAMP): requirements.txt setup.py package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	# setup.cfg puts the executables where `ros2 run` looks (lib/circumnav_ros); link them
	# into .venv/bin too, for the no-ROS world
	for exe in circumnav controller sim_robot mocap_range fleet_sim; do \
		ln -sf ../lib/circumnav_ros/$$exe $(VENV)/bin/$$exe; done
	touch $(STAMP)

# --force: a second `make demo` replaces the first one's bag and plot (once it has finished)
demo: setup
	$(PY) -m circumnav_ros.demo --force $(DEMO_ARGS)

test: setup
	$(PY) -m pytest -q $(PYTEST_ARGS)

$(VENV)/.bench-installed: requirements-bench.txt $(STAMP)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements-bench.txt
	touch $@

bench: setup $(VENV)/.bench-installed
	$(PY) -m circumnav_ros.bench $(BENCH_ARGS)

lint: setup
	$(PY) -m pytest -q test/package/test_flake8.py test/package/test_pep257.py

clean:
	rm -rf $(VENV) build install log *.egg-info demo_out
