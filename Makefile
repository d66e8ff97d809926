# Every target creates .venv when missing and installs the package from this checkout with pip.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
OUT    ?= out

.PHONY: demo test test-all lint bench report reproductions docs clean

# `make demo` installs only what the demo needs (the package and MuJoCo); `make test` the test extra.
$(VENV)/.installed-demo: setup.cfg pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[mujoco]"
	touch $@

$(VENV)/.installed-test: setup.cfg pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test]"
	touch $@

# The flagship: Ch. 3 robust MPC of P-2.54 declared, compiled to C, run against MuJoCo; figures in out/.
demo: $(VENV)/.installed-demo
	$(VENV)/bin/casadi-rmpc run flagship_ch3_mujoco --out $(OUT)/flagship_ch3_mujoco
	@echo "outputs: $(OUT)/flagship_ch3_mujoco (results.json, roa.png, trajectories.png, latency.png, codegen/)"

test: $(VENV)/.installed-test
	$(PY) -m pytest -q -m "not slow"

# ruff, configured in pyproject.toml (the `dev` extra pins nothing else it needs); CI runs it first
lint:
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	test -x $(VENV)/bin/ruff || $(PY) -m pip install -q "ruff>=0.6"
	$(VENV)/bin/ruff check .

test-all: $(VENV)/.installed-test
	$(PY) -m pytest -q

bench: $(VENV)/.installed-test
	$(VENV)/bin/casadi-rmpc bench --out $(OUT)/bench.json

# every scenario in full mode (about 50 min on 2 cores): out/report/REPORT.md, report.json, index.html
report: $(VENV)/.installed-test
	$(VENV)/bin/casadi-rmpc report --out $(OUT)/report

# REPRODUCTIONS.md is the full report's Markdown (tests/test_reproductions.py checks it lists every
# scenario's claims); `casadi-rmpc report --only ID --out $(OUT)/report` refreshes one scenario in it
reproductions: $(VENV)/.installed-test
	test -f $(OUT)/report/report.json || $(VENV)/bin/casadi-rmpc report --out $(OUT)/report
	$(PY) -c "import json, sys; sys.exit('$(OUT)/report is a fast-mode report' if json.load(open('$(OUT)/report/report.json'))['fast'] else 0)"
	cp $(OUT)/report/REPORT.md REPRODUCTIONS.md

# the user guide and API reference (docs/_build/html); warnings are errors, as in tests/test_docs.py
docs: $(VENV)/.installed-test
	$(PY) -m sphinx -E -W --keep-going -b html docs docs/_build/html

clean:
	rm -rf $(OUT) build *.egg-info
