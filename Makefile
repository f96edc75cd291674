# Entry points: `make run` and `make test` create .venv on first use (python3 -m venv) and
# install the package into it; a changed pyproject.toml reinstalls it.

PYTHON ?= python3
VENV := .venv
VENV_PYTHON := $(VENV)/bin/python
INSTALLED := $(VENV)/.installed
INSTALLED_DEV := $(VENV)/.installed-dev
INSTALLED_BENCH := $(VENV)/.installed-bench

.PHONY: run test bench lint clean

# The default workflow (config/config.yaml) on all cores; a rerun does only what is missing or
# out of date, and picks up a killed biaxial job from its checkpoint.
run: $(INSTALLED)
	$(VENV_PYTHON) -m snakemake --cores all --rerun-incomplete --printshellcmds

test: $(INSTALLED)
	$(VENV_PYTHON) -m pytest -q

# With the optional peer code (the `bench` extra, Akantu) installed, so that the report has the
# comparison; the benchmark says so and skips it where the wheel cannot be installed.
bench: $(INSTALLED_BENCH)
	$(VENV_PYTHON) -m fdem_core bench --report reports/benchmark.md

lint: $(INSTALLED_DEV)
	$(VENV_PYTHON) -m ruff check .

# The stamp is touched only after a successful install, so a failed install is retried.
$(INSTALLED): pyproject.toml
	test -x $(VENV_PYTHON) || $(PYTHON) -m venv $(VENV)
	$(VENV_PYTHON) -m pip install -e '.[test]'
	touch $@

$(INSTALLED_DEV): $(INSTALLED)
	$(VENV_PYTHON) -m pip install -e '.[dev]'
	touch $@

$(INSTALLED_BENCH): $(INSTALLED)
	if $(VENV_PYTHON) -m pip install -e '.[bench]'; then touch $@; else \
	  echo "the bench extra (akantu) could not be installed: the benchmark skips Akantu"; fi

# Generated outputs only; .venv stays (remove it by hand to rebuild the environment).
clean:
	rm -rf results/ logs/ benchmarks/ .snakemake/
