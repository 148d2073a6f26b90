# Quick start (README):  make demo   |   make test
# Each target creates .venv (CPU torch pinned), installs the project with its extras, the Debian
# libraries headless rendering needs when they are missing, and warms librosa's compiled code.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= mrd_out

.PHONY: demo test unit lint notebooks nbcheck slides bench stubs setup system-deps clean \
	course-models

demo: $(STAMP)
	$(BIN)/mrd demo --out $(OUT)

test: $(STAMP)
	$(BIN)/ruff check --no-cache .
	$(BIN)/python tools/warmup_librosa.py
	$(BIN)/python -m pytest -q tests
	$(BIN)/python tools/warm_cache.py
	MRD_FIGURES_DIR=$(CURDIR)/build/figures/cells $(BIN)/python -m pytest -q --nbval notebooks \
	  --nbval-sanitize-with notebooks/sanitize.cfg -p no:cacheprovider
	$(MAKE) slides
	$(MAKE) nbcheck-matplotlib
	$(MAKE) nbcheck-kernels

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

# Headless GL (EGL through Mesa llvmpipe), OSMesa as the second choice; FluidSynth and a General
# MIDI soundfont to render the held-out GM music set (mrdlib.data.gm_music; its tests skip without).
GL_PKGS := libegl1 libgl1-mesa-dri libosmesa6
SYNTH_PKGS := fluidsynth timgm6mb-soundfont
SF2_DIR ?= /usr/share/sounds/sf2
system-deps:
	@gl=; synth=; \
	if ! ldconfig -p | grep -q 'libEGL.so.1' || ! ldconfig -p | grep -q 'libOSMesa'; then gl="$(GL_PKGS)"; fi; \
	if ! command -v fluidsynth >/dev/null 2>&1 || ! { [ -f "$${MRD_SOUNDFONT:-/nonexistent}" ] \
	    || [ -f $(SF2_DIR)/TimGM6mb.sf2 ] || [ -f $(SF2_DIR)/FluidR3_GM.sf2 ] \
	    || [ -f $(SF2_DIR)/default-GM.sf2 ]; }; then synth="$(SYNTH_PKGS)"; fi; \
	if [ -n "$$gl$$synth" ]; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq || echo "warning: apt-get update failed; trying the cached package lists"; \
	    if [ -n "$$gl" ]; then DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	      --no-install-recommends $$gl >/dev/null \
	      || echo "warning: could not install GL libraries; rendering falls back to matplotlib"; fi; \
	    if [ -n "$$synth" ]; then DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	      --no-install-recommends $$synth >/dev/null \
	      || echo "warning: could not install $$synth; the GM music set cannot be rendered"; fi; \
	  else \
	    [ -z "$$gl" ] || echo "note: install $$gl for GL rendering"; \
	    [ -z "$$synth" ] || echo "note: install $$synth to render the GM music set"; \
	  fi; \
	fi

notebooks: $(STAMP)
	$(BIN)/python tools/warm_cache.py
	$(BIN)/python tools/nbtool.py build

nbcheck: $(STAMP)
	$(BIN)/python tools/nbtool.py check

# Lecture material from the stored notebooks: build/slides/NN_name.slides.html (reveal.js) and
# build/figures/NN_name_K.png (+ .svg). Figures re-made by the nbval run of `make test` (or by
# `tools/slides.py --execute`) are 200 dpi PNG and SVG; others are the stored PNG.
slides: $(STAMP)
	$(BIN)/python tools/slides.py

# The students' copy: build/student/NN_name.ipynb, the stored notebooks without their solution
# cells (collapsed "Solution" markdown, cells tagged `solution`) and with every output cleared.
.PHONY: student nbcheck-matplotlib
student: $(STAMP)
	$(BIN)/python tools/student_copy.py --out build/student

# Strict nbval with the matplotlib renderer forced (MRD_RENDER_BACKEND, mrdlib/render/frames.py):
# proves the stored outputs do not depend on EGL/OSMesa being installed. Cells whose output names
# the machine (versions, the renderer in use, timings) carry NBVAL_IGNORE_OUTPUT.
nbcheck-matplotlib: $(STAMP)
	$(BIN)/python tools/warm_cache.py
	MRD_RENDER_BACKEND=matplotlib $(BIN)/python -m pytest -q --nbval notebooks \
	  --nbval-sanitize-with notebooks/sanitize.cfg -p no:cacheprovider

# The shipped course models (mrdlib/course/models/): trained in an empty cache and written with
# their manifest (hashes, recipe, key, time). Then regenerate the notebooks and the benchmarks.
course-models: $(STAMP)
	$(BIN)/python tools/course_models.py

# Strict nbval on the same stored outputs under other floating-point kernels than the machine's
# own (OpenBLAS's, torch's, one OpenMP thread): the outputs must not depend on the CPU.
# NB_KERNELS picks them; SandyBridge/default differ from what any AVX2 or AVX512 CPU picks itself.
NB_KERNELS ?= OPENBLAS_CORETYPE=SandyBridge ATEN_CPU_CAPABILITY=default OMP_NUM_THREADS=1
.PHONY: nbcheck-kernels
nbcheck-kernels: $(STAMP)
	$(BIN)/python tools/warm_cache.py
	env $(NB_KERNELS) $(BIN)/python -m pytest -q --nbval notebooks \
	  --nbval-sanitize-with notebooks/sanitize.cfg -p no:cacheprovider

stubs: $(STAMP)
	$(BIN)/python -m mrdlib.data.synth --write-stubs data_stubs

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) $(OUT)
