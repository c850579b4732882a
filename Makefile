# Quick start (each sets itself up in .venv on first use):
#   make sitl    the main job: a headless multi-aircraft SITL session (MAVLink/UDP) on the default mission
#   make test    the test suite
PY ?= python3
VENV := .venv
STAMP := $(VENV)/.installed-stamp
OUT ?= runs/default

.PHONY: sitl test setup bytecode clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --disable-pip-version-check -e '.[test]'
	$(VENV)/bin/pip install --quiet --disable-pip-version-check --no-deps MAVProxy==1.8.75
	touch $(STAMP)

# the package's bytecode, as a regular pip install writes it: with PYTHONDONTWRITEBYTECODE
# set, Python never caches it, and every process (4 in a SITL session) would compile the
# generated MAVLink dialect (wire/cpfmav.py, 2.3 MB) again, ~0.8 s each; up to date, ~0.1 s
bytecode: $(STAMP)
	$(VENV)/bin/python -m compileall -q cpf_guidance

setup: $(STAMP) bytecode

# empty: cpf sitl's own default (mission_configs/default.yaml, shipped with the package)
MISSION ?=

sitl: $(STAMP) bytecode
	$(VENV)/bin/cpf sitl $(MISSION) --out $(OUT)

PYTEST_ARGS ?=
# pytest-xdist workers (0: one process, no xdist); a module whose tests share an expensive
# module-scoped run is kept on one worker by its xdist_group mark (--dist loadgroup)
TEST_WORKERS ?= 2

test: $(STAMP) bytecode
	$(VENV)/bin/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup $(PYTEST_ARGS)

clean:
	rm -rf $(VENV) runs
