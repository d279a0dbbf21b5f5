# Every target bootstraps .venv on a fresh machine that has only Python 3.11+ and make.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test check bench clean warm browser broker etcd

$(STAMP): pyproject.toml
	@echo "make: installing antfleet and its dependencies into $(VENV) (a few minutes the first time)"
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The planner's numba kernels compile once into the cache (about 90 s on 2 cores),
# so no demo, fleet or test waits for them; a warm cache makes this a second's check.
warm: $(STAMP)
	$(BIN)/antfleet warmup

demo: warm
	$(BIN)/antfleet demo --out demo-out

# The dashboard's browser test drives Debian's chromium through Playwright, whose own
# browser download cannot work here (no internet beyond the package registries).
# Installed when missing and we are root; otherwise the test fails saying so.
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "make: installing Debian's chromium for tests/e2e/test_web.py"; \
	    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
	      apt-get install -y -qq chromium >/dev/null; } || \
	      echo "make: could not install chromium: tests/e2e/test_web.py will fail"; \
	  else \
	    echo "make: no chromium and no root apt-get to install it: tests/e2e/test_web.py will fail"; \
	  fi; }

# The VDA 5050 tests run a real MQTT broker: Debian's mosquitto, installed the same way.
# Without it they run on pip's amqtt (a dependency), slower to start.
broker:
	@command -v mosquitto >/dev/null 2>&1 || test -x /usr/sbin/mosquitto || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "make: installing Debian's mosquitto for the VDA 5050 tests"; \
	    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
	      apt-get install -y -qq mosquitto >/dev/null; } || \
	      echo "make: could not install mosquitto: the VDA 5050 broker tests use amqtt"; \
	  else \
	    echo "make: no mosquitto and no root apt-get to install it: the VDA 5050 broker tests use amqtt"; \
	  fi; }

# The hot-standby tests (tests/ha) run a real 3-member etcd cluster on loopback: Debian's
# etcd-server, installed the same way. Without it those tests skip, saying why.
etcd:
	@command -v etcd >/dev/null 2>&1 || test -x /usr/bin/etcd || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "make: installing Debian's etcd-server for the hot-standby tests"; \
	    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
	      apt-get install -y -qq etcd-server >/dev/null; } || \
	      echo "make: could not install etcd-server: the hot-standby tests will skip"; \
	  else \
	    echo "make: no etcd and no root apt-get to install it: the hot-standby tests will skip"; \
	  fi; }

test: warm browser broker etcd
	$(BIN)/python -m pytest -q

check: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

bench: warm
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	$(BIN)/python -m benchmarks.run_all

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
