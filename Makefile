PY ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv test demo lint bench screenshot clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	@$(PY) -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null \
		|| { echo "error: Python >= 3.11 is required (set PY=/path/to/python3.11)"; exit 2; }
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

test: venv
	$(BIN)/ruff check .
	QT_QPA_PLATFORM=offscreen $(BIN)/python -m pytest -q

demo: venv
	QT_QPA_PLATFORM=offscreen $(BIN)/teleop run scenarios/squeeze.toml --realtime --out runs/demo

lint: venv
	$(BIN)/ruff check .

bench: venv
	$(BIN)/teleop bench

# 30 min realtime hold: memory per process every minute, loop statistics, a verdict
soak: venv
	$(BIN)/teleop soak --minutes $(or $(MINUTES),30) --out runs/soak

# The dashboard in a real X server (needs Debian's xvfb libxcb-cursor0 libxcb-icccm4 libxcb-keysyms1)
screenshot: venv
	$(BIN)/python -m gui.xvfb_screenshot --out docs/dashboard.png

clean:
	rm -rf $(VENV) runs .pytest_cache
