# Quick start (README):  make demo   |   make test
# Each target creates .venv (CPU torch pinned), installs the project with its extras, the Debian
# libraries headless rendering needs when they are missing, and warms librosa's compiled code.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= mrd_out

.PHONY: demo test unit lint notebooks nbcheck bench stubs setup system-deps clean

demo: $(STAMP)
	$(BIN)/mrd demo --out $(OUT)

test: $(STAMP)
	$(BIN)/ruff check --no-cache .
	$(BIN)/python tools/warmup_librosa.py
	$(BIN)/python -m pytest -q tests
	$(BIN)/python tools/warm_cache.py
	$(BIN)/python -m pytest -q --nbval notebooks --nbval-sanitize-with notebooks/sanitize.cfg -p no:cacheprovider

lint: $(STAMP)
	$(BIN)/ruff check --no-cache .

unit: $(STAMP)
	$(BIN)/python -m pytest -q tests

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(MAKE) system-deps
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e ".[render,notebooks,dev]"
	# pyrender 0.1.45 pins PyOpenGL 3.1.0, whose OSMesa support is broken; 3.1.7 keeps EGL working
	# and makes OSMesa a real second choice (pip check reports the pin; that is expected).
	$(BIN)/python -m pip install -q --no-deps PyOpenGL==3.1.7
	$(BIN)/python -m ipykernel install --sys-prefix --name python3 >/dev/null
	$(BIN)/python tools/warmup_librosa.py
	touch $(STAMP)

# Headless GL (EGL through Mesa llvmpipe), OSMesa as the second choice.
system-deps:
	@if ! ldconfig -p | grep -q 'libEGL.so.1' || ! ldconfig -p | grep -q 'libOSMesa'; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
	      libegl1 libgl1-mesa-dri libosmesa6 >/dev/null) \
	    || echo "warning: could not install GL libraries; rendering falls back to matplotlib"; \
	  else echo "note: install libegl1 libgl1-mesa-dri libosmesa6 for GL rendering"; fi; \
	fi

notebooks: $(STAMP)
	$(BIN)/python tools/warm_cache.py
	$(BIN)/python tools/nbtool.py build

nbcheck: $(STAMP)
	$(BIN)/python tools/nbtool.py check

stubs: $(STAMP)
	$(BIN)/python -m mrdlib.data.synth --write-stubs data_stubs

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) $(OUT)
