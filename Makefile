# gdbench: `make setup` installs everything a fresh machine lacks; `make test` runs the layering contracts and
# every test (what CI runs); `make test-fast` the contracts, the unit tests and one real episode per family.
PY ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= osmesa

.PHONY: setup system venv test test-fast lint lint-imports spatial object kitchen bench clean

setup: system venv

system:
	@if ! ldconfig -p | grep -q libOSMesa; then \
	  echo "installing Debian's libosmesa6 (software OpenGL for headless MuJoCo rendering)"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libosmesa6 >/dev/null; \
	fi
	@if ! command -v pdflatex >/dev/null; then \
	  echo "installing a LaTeX engine with booktabs (the tests compile the LaTeX tables)"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
	    texlive-latex-base texlive-latex-recommended >/dev/null; \
	fi

venv: $(BIN)/gdbench

$(BIN)/gdbench: pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/pip install -q --upgrade "pip>=24"
	$(BIN)/pip install -q -e ".[dev]"
	@touch $@

test: setup lint-imports
	$(BIN)/python -m pytest -q -ra

test-fast: venv lint-imports
	$(BIN)/python -m pytest -q -ra -m "not slow"

lint-imports: venv
	$(BIN)/lint-imports

lint: venv
	$(BIN)/ruff check gdbench tests bench

spatial: setup
	$(BIN)/gdbench run --suite libero_spatial --policy scripted
	$(BIN)/gdbench report tables

object: setup
	$(BIN)/gdbench run --suite libero_object --policy scripted
	$(BIN)/gdbench report tables

kitchen: setup
	$(BIN)/gdbench run --suite robocasa_h50 --policy scripted
	$(BIN)/gdbench report tables

bench: venv
	$(BIN)/python bench/bench_step.py
	$(BIN)/python bench/bench_remote.py

clean:
	rm -rf $(VENV) *.egg-info
