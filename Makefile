# Two commands do all the set-up: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[dev,plot]'
	# an editable install is not byte-compiled (a wheel is); where PYTHONDONTWRITEBYTECODE
	# is set, every start would compile loadcap's sources again (~0.3 s)
	$(BIN)/python -m compileall -q loadcap
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/loadcap solve robots/yang3dof.toml

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/seed_paper.py
	$(BIN)/python benchmarks/models.py
	$(BIN)/python benchmarks/scaling.py

clean:
	rm -rf $(VENV) build *.egg-info
