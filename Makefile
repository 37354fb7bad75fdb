# Fresh machine: `make demo` sets up .venv and runs the main job; `make test` sets up
# .venv (if missing) and runs the suite.  Nothing else needs installing by hand.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11), "ubot needs Python 3.11 (drake==1.51.1 wheel)"'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/ubot demo

# The suite runs on every core (pytest-xdist); a file's tests stay on one worker so that
# its module fixtures (the Table 3.3 transitions, the skill scenes) are built once.
test: $(STAMP)
	$(BIN)/python -m pytest -n auto --dist loadfile

bench: $(STAMP)
	$(BIN)/ubot bench plant

clean:
	rm -rf $(VENV) out *.egg-info
