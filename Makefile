VENV ?= .venv
PY := $(VENV)/bin/python
# Database tests run on SQLite and on this PostgreSQL (override to point elsewhere).
export AUTOLABEL_TEST_POSTGRES_URL ?= postgresql+psycopg://postgres@127.0.0.1:5432/test
# The browser test drives Debian's chromium (tests/test_ui.py reads the same variable).
export AUTOLABEL_TEST_CHROMIUM ?= /usr/bin/chromium
PIP_FLAGS := -c constraints.txt $(if $(wildcard /opt/wheels),--find-links /opt/wheels)

# $(call debian,PROGRAM,PACKAGES): PROGRAM (a command or a path) is there, or PACKAGES are
# installed with apt where this runs as root; otherwise the error is the command to run.
define debian
@command -v $(1) >/dev/null || { \
  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
    apt-get update && apt-get install -y --no-install-recommends $(2); \
  else \
    echo "$(1) is missing: run  sudo apt-get update && sudo apt-get install -y --no-install-recommends $(2)" >&2; \
    exit 1; \
  fi; }
endef

.PHONY: install chromium test bench run

$(VENV)/.installed: pyproject.toml constraints.txt
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q $(PIP_FLAGS) -e '.[test]'
	touch $@

# npm ci writes node_modules/.package-lock.json: three.js and the browser driver, as locked.
node_modules/.package-lock.json: package-lock.json
	$(call debian,npm,nodejs npm)
	npm ci --no-audit --no-fund

install: $(VENV)/.installed node_modules/.package-lock.json

chromium:
	$(call debian,$(AUTOLABEL_TEST_CHROMIUM),chromium)

test: install chromium
	$(PY) -m pytest -q

bench: $(VENV)/.installed
	$(PY) -m bench

run: $(VENV)/.installed
	$(VENV)/bin/autolabel run
