# Two commands for a fresh machine:
#   make demo   create .venv, install faultcast, run the main job (writes out/)
#   make test   create .venv, install faultcast with its test extra, run the tests
#   make test-slow  the slow tests (CI runs both)
#   make bench  also installs the bench extra (the lppls package, for the comparison)
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
OUT    ?= out

.PHONY: demo test test-slow bench docs docs-quick clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $@

demo: $(VENV)/.installed
	$(VENV)/bin/faultcast demo --out $(OUT)

test: $(VENV)/.installed
	$(PY) -m pytest -q

test-slow: $(VENV)/.installed
	$(PY) -m pytest -q -m slow

$(VENV)/.bench-installed: $(VENV)/.installed
	$(PY) -m pip install -q -e '.[test,bench]'
	touch $@

bench: $(VENV)/.bench-installed
	$(PY) -m bench.f16
	$(PY) -m bench.fdi
	$(PY) -m bench.fdi_design
	$(PY) -m bench.isolation_fit
	$(PY) -m bench.fdi_monitor
	$(PY) -m bench.lppl
	$(PY) -m bench.robust

$(VENV)/.installed-docs: $(VENV)/.installed
	$(PY) -m pip install -q -e '.[test,docs]'
	touch $@

# the documentation site in docs/_build/html: API reference and the executed user guide
docs: $(VENV)/.installed-docs
	$(PY) -m sphinx -W --keep-going -q -b html docs docs/_build/html

# the same with the guide's examples on small settings (CI)
docs-quick: $(VENV)/.installed-docs
	DOCS_QUICK=1 $(PY) -m sphinx -W --keep-going -q -b html docs docs/_build/html

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache docs/_build docs/api docs/guide
