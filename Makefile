# Every target bootstraps .venv on a fresh machine that has only Python 3.11+ and make.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test check bench clean warm sysdeps browser broker etcd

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

# Programs the tests run that pip cannot provide, from Debian, installed when missing and
# we are root (one apt-get update for all that are missing):
#   chromium     the dashboard's browser test (Playwright's own download cannot work here;
#                without it that test fails, saying why)
#   mosquitto    the VDA 5050 tests' MQTT broker (without it they run on pip's amqtt)
#   etcd-server  the hot-standby tests' 3-member cluster (without it they skip, saying why)
# `make browser`, `make broker` and `make etcd` install one of them.
DEPS_sysdeps := chromium=chromium mosquitto=mosquitto etcd=etcd-server
DEPS_browser := chromium=chromium
DEPS_broker := mosquitto=mosquitto
DEPS_etcd := etcd=etcd-server
sysdeps browser broker etcd:
	@missing=""; for dep in $(DEPS_$@); do prog=$${dep%%=*}; \
	  command -v $$prog >/dev/null 2>&1 || test -x /usr/sbin/$$prog || missing="$$missing $${dep#*=}"; \
	done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "make: installing Debian's$$missing for the tests"; \
	    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
	      apt-get install -y -qq $$missing >/dev/null; } || \
	      echo "make: could not install$$missing: the tests that need them say so"; \
	  else \
	    echo "make: no$$missing and no root apt-get to install it: the tests that need them say so"; \
	  fi; \
	fi

test: warm sysdeps
	$(BIN)/python -m pytest -q

check: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

bench: warm
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	$(BIN)/python -m benchmarks.run_all

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
