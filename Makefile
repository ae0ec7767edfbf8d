# The two set-up commands of the README: `make demo` and `make test`.
# Both create .venv at the repo root when absent and install the project into it.
PY ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP_RUN := $(VENV)/.installed-run
STAMP_TEST := $(VENV)/.installed-test

.PHONY: demo test lint bench clean apt-test warm

# Debian packages the tests need: dump1090-mutability is the independent decoder that checks
# our I/Q; it also brings Debian's librtlsdr0 0.6.0, as on Raspberry Pi OS, so the tests prove
# pyrtlsdr still loads the librtlsdr bundled by pyrtlsdrlib. chromium is the headless browser
# the live map's test drives (through Playwright's executable_path: no browser download).
# systemd brings systemd-analyze, which scores the hardened unit offline (tests/test_rpi_unit.py);
# no running systemd needed.
APT_TEST := dump1090-mutability chromium systemd util-linux
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

$(VPY):
	$(PY) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip

$(STAMP_RUN): pyproject.toml | $(VPY)
	$(VPY) -m pip install --quiet -e .
	touch $@

$(STAMP_TEST): pyproject.toml | $(VPY)
	$(VPY) -m pip install --quiet -e '.[test]'
	touch $@ $(STAMP_RUN)

# Compile every numba kernel once into the user's cache (~/.cache/adsb-bridge/numba, see
# rpi/jit_cache.py), with progress and times; a second run only loads them (about 1 s).
warm: $(STAMP_RUN)
	$(VENV)/bin/adsb-bridge warm

demo: warm
	$(VENV)/bin/adsb-bridge demo

apt-test:
	@missing=; for p in $(APT_TEST); do \
	  dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q 'install ok installed' || missing="$$missing $$p"; \
	done; [ -z "$$missing" ] || { \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $$missing; }

# Most tests wait on real sockets, peer programs and vehicles flying in real time (the suite
# keeps about 0.4 of a core busy), so they run in 3 worker processes (pytest-xdist): about 6
# minutes here instead of 11.5. `make test TEST_WORKERS=0` runs them in one process.
TEST_WORKERS ?= 3

test: $(STAMP_TEST) apt-test warm
	$(VPY) -m ruff check .
	$(VPY) -m mypy
	$(VPY) -m pytest -q -n $(TEST_WORKERS)

bench: $(STAMP_TEST)
	$(VPY) -m pip install --quiet -e '.[test,bench]'
	for b in benchmarks/*.py; do echo "== $$b"; $(VPY) $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis
