PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CORE := $(VENV)/.installed-core

.PHONY: demo test test-loaded lint install proto clean netns-tools browser-tools

$(BIN)/python:
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) on PATH (or run: make PYTHON=/path/to/python3.11)"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

# the core: what running and recording a scenario needs (make demo). pybullet's wheel carries
# 140 MB of example robot models (pybullet_data) that UTSim never loads: they are left out.
$(CORE): $(BIN)/python pyproject.toml
	$(BIN)/pip install --quiet -e .
	rm -rf $$($(BIN)/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/pybullet_data
	touch $(CORE)

# every extra, the tests' packages and the ground station the MAVProxy test drives
$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/pip install --quiet -e '.[all,test,gcs]'
	touch $(STAMP) $(CORE)

install: $(STAMP)
	@if [ -d .git ]; then git config core.hooksPath .githooks; fi

demo: $(CORE)
	$(BIN)/utsim run scenarios/paper/basic.xml --out runs/basic --force
	@cat runs/basic/summary.json

# Network tests build their own hosts in network namespaces: they need iproute2 (installed when missing, as root).
netns-tools:
	@command -v ip >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq iproute2); } || \
		echo "note: iproute2 is missing; the network-namespace tests will fail"

# The live-view test drives headless Chromium through chromedriver (installed when missing, as root).
browser-tools:
	@{ command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; } || \
		{ [ "$$(id -u)" = 0 ] && (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver); } || \
		echo "note: chromium or chromium-driver is missing; tests/test_view.py will fail"

test: lint netns-tools browser-tools
	$(BIN)/python -m pytest -q tests

# The suite on a busy machine: two CPU-bound processes beside it for its whole length (stopped with it). A test
# that fails here waits on wall time where it should wait on sim time or an event.
test-loaded: lint netns-tools browser-tools
	@pids=""; for i in 1 2; do sh -c 'while :; do :; done' & pids="$$pids $$!"; done; \
		trap 'kill $$pids 2>/dev/null' EXIT INT TERM; \
		$(BIN)/python -m pytest -q tests

# pyflakes, pycodestyle, bugbear, pyupgrade and import order, then the types (pyproject.toml [tool.ruff], [tool.mypy])
# ruff and mypy, the import layers and cycles (tests/test_layers.py), commit subjects of at most 72 characters
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -q -p no:cacheprovider tests/test_layers.py
	@if [ -d .git ]; then sh .githooks/check-subjects; fi

# Regenerate utsim/proto/utsim_pb2.py from utsim/proto/utsim.proto (needs the dev extra).
proto: $(BIN)/python
	$(BIN)/pip install --quiet grpcio-tools
	$(BIN)/python -m grpc_tools.protoc -Iutsim/proto --python_out=utsim/proto --pyi_out=utsim/proto utsim/proto/utsim.proto

clean:
	rm -rf $(VENV) runs build *.egg-info
