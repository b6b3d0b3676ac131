# Set-up and entry points. `make demo` and `make test` each create the virtual environment first.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: demo test install lint clean

$(BIN)/transvisdrone: pyproject.toml requirements/test.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.14.1 torchvision==0.29.1
	$(BIN)/pip install -q -e ".[dev,export,openvino]"
	$(BIN)/pip install -q -r requirements/test.txt
	$(BIN)/pip install -q --no-deps -r requirements/test-nodeps.txt
	touch $@

install: $(BIN)/transvisdrone

demo: install
	$(BIN)/transvisdrone demo

test: install
	$(BIN)/python -m pytest

lint: install
	$(BIN)/ruff check src tests

clean:
	rm -rf $(VENV) build *.egg-info
