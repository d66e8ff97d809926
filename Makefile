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

demo: $(STAMP)
	$(VENV)/bin/casadi-rmpc run sets_p2_25 --out $(OUT)/sets_p2_25
	$(VENV)/bin/casadi-rmpc run ex2_3_disturbance_feedback_roa --out $(OUT)/ex2_3_disturbance_feedback_roa

test: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

test-all: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(VENV)/bin/casadi-rmpc bench --out $(OUT)/bench.json

clean:
	rm -rf $(OUT) build *.egg-info
