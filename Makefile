# The README's two commands: `make study` and `make test`. Both set everything up first.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
export MUJOCO_GL ?= egl

.PHONY: install study test lint bench models clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "error: Python 3.11+ is needed (found %d.%d); run: make PYTHON=python3.11" % sys.version_info[:2])'
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

install: $(STAMP)

study: $(STAMP)
	$(PY) -m study reproduce --out results

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)   # ruff, then the type checker (config in pyproject.toml)
	$(PY) -m ruff check .
	$(PY) -m mypy

models: $(STAMP)   # regenerate models/platform.xml and scene.xml from sim/mjcf.py
	$(PY) -c "from sim.mjcf import write_model_files; print(*write_model_files())"

bench: $(STAMP)
	$(PY) -m study bench kinematics

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache *.egg-info
