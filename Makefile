# Every target creates .venv when missing and installs the package from this checkout with pip.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out

.PHONY: demo test test-all bench clean

$(STAMP): setup.cfg pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test]"
	touch $(STAMP)

# The flagship: Ch. 3 robust MPC of P-2.54 declared, compiled to C, run against MuJoCo; figures in out/.
demo: $(STAMP)
	$(VENV)/bin/casadi-rmpc run flagship_ch3_mujoco --out $(OUT)/flagship_ch3_mujoco
	@echo "outputs: $(OUT)/flagship_ch3_mujoco (results.json, roa.png, trajectories.png, latency.png, codegen/)"

test: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

test-all: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(VENV)/bin/casadi-rmpc bench --out $(OUT)/bench.json

clean:
	rm -rf $(OUT) build *.egg-info
