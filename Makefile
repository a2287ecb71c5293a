# Two set-up commands: `make demo` and `make test`. Both create .venv/ when missing and
# install the project (editable, with test extras) only when pyproject.toml changed.
PY ?= python3
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: demo test install bench bench-render bench-gyoto clean

$(VENV)/bin/python:
	$(PY) -m venv $(VENV)

$(STAMP): pyproject.toml | $(VENV)/bin/python
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/bhlut demo

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports
	$(VENV)/bin/python -m pytest -q -n auto --durations=12

bench: $(STAMP)
	$(VENV)/bin/python benchmarks/bvp.py

bench-render: $(STAMP)
	$(VENV)/bin/python benchmarks/render_fps.py

bench-gyoto: $(STAMP)
	$(VENV)/bin/python benchmarks/gyoto_images.py
	$(VENV)/bin/python benchmarks/gyoto_disc.py

clean:
	rm -rf $(VENV) build *.egg-info
