# Two entry points: `make demo` and `make test` (CI's command; `make test-fast` leaves out the tests
# marked blender, ray, torch or slow). All create .venv when needed and are idempotent.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DEMO_OUT ?= demo_output

.PHONY: demo test test-fast venv system-deps benchmark clean

venv: $(STAMP)

# pyrealsense2 links against libusb; install it from Debian when we are allowed to.
system-deps:
	@bash scripts/system_deps.sh

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory system-deps
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[all]"
	$(PY) -m specdepth.depth._kernels
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/specdepth demo -o $(DEMO_OUT)

test: $(STAMP)
	$(PY) -m pytest -q

# markers: pyproject.toml, set by tests/conftest.py
test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not blender and not ray and not torch and not slow"

benchmark: $(STAMP)
	$(PY) benchmarks/solver.py

clean:
	rm -rf $(VENV) $(DEMO_OUT) build src/*.egg-info
