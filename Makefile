# Set-up and entry points. `make demo` and `make test` work on a fresh machine: they install the
# system packages (as root, with apt-get), create .venv with Python 3.12 and install the project.

VENV    := .venv
BIN     := $(VENV)/bin
# Python 3.12: on PATH, or from pyenv's versions folder (where a bare `python3.12` shim may refuse).
PYTHON  ?= $(shell for p in python3.12 $$HOME/.pyenv/versions/3.12*/bin/python3.12 /usr/local/bin/python3.12 /usr/bin/python3.12; do \
             $$p -c 'import sys; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1 && { echo $$p; break; }; done)
APT_PKGS := libusb-1.0-0 libegl1 libgl1 libglx-mesa0 libegl-mesa0 libgomp1 chromium
DEMO    := scenes/demo.yaml
# franka-sim (the libfranka protocol on MuJoCo, for the Franka driver's tests) pins numpy 1.26: its own
# environment, as a real robot is another machine. Its FR3 model comes from shared/ beside the repository.
SIM_VENV := .venv-franka-sim
export FR3_MJCF ?= $(abspath $(CURDIR)/../shared/robots/fr3_nomesh.xml)

.PHONY: demo test bench system-deps venv clean

demo: venv
	@t0=$$(date +%s); \
	$(BIN)/bestview sense $(DEMO) --phi 55 --theta 244 --out out/demo/sense && t1=$$(date +%s) && \
	$(BIN)/bestview plan $(DEMO) --method bo --out out/demo/plan && t2=$$(date +%s) && \
	echo "make demo: sense $$((t1 - t0)) s, plan $$((t2 - t1)) s (install: see above, once)"

test: venv $(SIM_VENV)/.installed
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup --durations=25

# Every benchmark under bench/, each rewriting its committed results table; the README's table lists
# the same commands. Times on 2 shared cores: foundation and calibration about a minute each,
# speed see bench/speed, inspection about 40 min (8 scenes), reconstruction about 15 min (its planner runs resume from
# out/bench_reconstruction), matching about 35 min then its timing a few minutes (timing wants a quiet
# machine), the thesis's experiments about 45 min (resume with --reuse). `make -k bench` goes on past
# a failing one; run a single line to redo one table.
bench: venv $(SIM_VENV)/.installed
	$(BIN)/python bench/foundation.py --out bench/foundation.md
	$(BIN)/python bench/calibration/bench_calibration.py --trials 100 --out bench/calibration/results.md
	$(BIN)/python bench/speed/run.py --out bench/speed/results.md
	$(BIN)/python bench/inspection/bench_inspection.py --trials 9 --workers 2 --out bench/inspection/results.md
	$(BIN)/python bench/inspection/agreement.py --workers 1 --out bench/inspection/agreement.md
	$(BIN)/python bench/reconstruction/run.py --out bench/reconstruction/results.md
	$(BIN)/python bench/suite/check.py --out bench/suite
	$(BIN)/python bench/suite/run.py --out bench/suite/results.md --seeds 10
	$(BIN)/python bench/suite/run.py --out bench/suite/results_4d.md --seeds 3 --seeds-2d 0 --four-d --reference 500 \
	  --only block_clamp_right block_shelf_left bottle_bracket_far bottle_shelf_right bottle_tote_low bracket_clamp_far bracket_plate_left
	$(BIN)/python bench/matching/run.py --out bench/matching --other-grid 8
	$(BIN)/python bench/matching/timing.py --views bench/matching/views.csv --out bench/matching/timing.md --opencv --max-views 12
	$(BIN)/python bench/real_cells/bench_franka.py --trials 10 --out bench/real_cells/results.md
	$(BIN)/python bench/thesis_experiments/run.py --out bench/thesis_experiments/results.md --seeds 10 --sensitivity-seeds 3

venv: $(VENV)/.installed

# setuptools warns at every editable install that a folder named like the package may shadow it
# (that folder is the point of -e): silenced by its message, nothing else.
$(VENV)/.installed: pyproject.toml | system-deps
	@test -n "$(PYTHON)" || { echo "Python 3.12 not found: install it or pass PYTHON=/path/to/python3.12"; exit 1; }
	@t0=$$(date +%s); \
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV); \
	$(BIN)/python -m pip install --quiet --upgrade pip && \
	PYTHONWARNINGS='ignore:Editable installation' $(BIN)/python -m pip install --quiet -e '.[test]' && \
	t1=$$(date +%s) && \
	$(BIN)/python -m bestview_drake.cli.warmup && t2=$$(date +%s) && \
	echo "install: pip $$((t1 - t0)) s, numba warm-up $$((t2 - t1)) s" && touch $@

$(SIM_VENV)/.installed:
	@test -n "$(PYTHON)" || { echo "Python 3.12 not found: install it or pass PYTHON=/path/to/python3.12"; exit 1; }
	test -x $(SIM_VENV)/bin/python || $(PYTHON) -m venv $(SIM_VENV)
	$(SIM_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(SIM_VENV)/bin/python -m pip install --quiet 'franka-sim>=1.1,<2'
	touch $@

system-deps:
	@missing=$$(for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "Installing system packages: $$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	  else \
	    echo "Missing system packages (install them with apt-get as root): $$missing"; \
	  fi; \
	fi

clean:
	rm -rf $(VENV) $(SIM_VENV) out
