# phasemag: two commands.
#   make demo   set up, build, run the main job (the built-in synthetic study)
#   make test   set up, build, run the whole test suite (what CI runs)

SHELL := /bin/bash
CARGO ?= cargo
export XDG_RUNTIME_DIR ?= /tmp/phasemag-xdg
BIN := target/release/phasemag

.PHONY: demo demo-real docs-images test test-slurm test-long test-python setup setup-tools gpu-driver build bench

# The built-in Table 1 study through both magnification methods side by side, sized to finish
# on a 2-core machine with the software driver (lavapipe) in under 10 minutes; the report says
# what was reduced. On a real GPU, try `target/release/phasemag sweep -o report/
# --magnifications eulerian,lagrangian` for the full 1000×500, 125-frame clip.
DEMO_ARGS ?= --scale 0.5 --frames 25 --max-iter 20 --alphas 0:12:3 --depths auto,ref --magnifications eulerian,lagrangian

# Install the software Vulkan driver (lavapipe) when phasemag finds no GPU adapter.
gpu-driver: build
	@mkdir -p $(XDG_RUNTIME_DIR)
	@if ! $(BIN) info >/dev/null 2>&1; then \
	  echo "phasemag: no GPU adapter found; installing the software Vulkan driver (lavapipe)"; \
	  if command -v apt-get >/dev/null 2>&1; then \
	    apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y mesa-vulkan-drivers libvulkan1; \
	  else \
	    echo "phasemag: not a Debian/Ubuntu system: install a Vulkan driver (Mesa lavapipe or your GPU's) by hand" >&2; exit 1; \
	  fi; \
	  $(BIN) info >/dev/null || { echo "phasemag: still no GPU adapter after installing lavapipe" >&2; exit 1; }; \
	fi

# ffmpeg reads and writes video files (tests use it on ../shared/data/tacoma_bridge.mp4);
# headless Chromium opens the HTML reports in a test (every figure decodes, no console error);
# the Python package is tested in a venv (Debian's python3 needs python3-venv for that).
setup-tools:
	@if ! command -v ffmpeg >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then \
	  apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y ffmpeg; \
	fi
	@if ! command -v chromium >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then \
	  apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y chromium; \
	fi
	@if ! python3 -c 'import ensurepip, venv' >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then \
	  apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y python3-venv python3-pip; \
	fi

setup: gpu-driver setup-tools

build:
	$(CARGO) build --release

demo: setup
	$(BIN) info
	$(BIN) sweep -o report/ $(DEMO_ARGS)
	@echo "phasemag: the report is in report/report.html (each method's in report/eulerian/ and report/lagrangian/)"

# The same study on a real recording: the vibrating beam (≈ 18 Hz at 150 fps effective),
# ROI on the beam's edges.
demo-real: setup
	$(BIN) sweep ../shared/data/data_showcase.cih -o report-real/ --roi 300,4,200,24 --axis y --band 15,21 --max-iter 30
	@echo "phasemag: the report is in report-real/report.md"

# The README's pictures (docs/img/beam_*), remade from ../shared/data.
docs-images: setup
	bash docs/make-images.sh

# The suite is one test binary (tests/suite); the two tests that watch this process's memory
# run on their own afterwards, so other tests' allocations do not disturb them.
MEMORY_TESTS := long_stream:: video_streaming::

# clippy --all-targets compiles the benches' code too; `make bench` builds and runs them (in
# the bench profile, a second build of the library).
test: setup
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --all-targets -- -D warnings
	$(CARGO) clippy --release -p phasemag-python -- -D warnings
	PHASEMAG_REQUIRE_GPU=1 $(CARGO) test --release -- $(addprefix --skip ,$(MEMORY_TESTS))
	PHASEMAG_REQUIRE_GPU=1 $(CARGO) test --release --test suite -- $(MEMORY_TESTS) --test-threads=1
	$(CARGO) run --release --example magnify
	$(CARGO) run --release --example track
	$(MAKE) test-slurm
	$(MAKE) test-python

# A live one-node Slurm cluster on this machine (installs slurm-wlm and munge; needs root) runs
# docs/phasemag-array.sbatch as a 3-task job array; the stitched result must equal one run.
test-slurm: setup
	bash tests/slurm/local-cluster.sh

# The Python package (python/): built into a venv under target/ (sharing the Cargo target
# directory) and tested with pytest against the CLI, pyidi interop included.
PYVENV := $(abspath target/venv)
test-python: setup
	@test -x $(PYVENV)/bin/python || python3 -m venv $(PYVENV)
	$(PYVENV)/bin/pip install -q --disable-pip-version-check 'maturin>=1.16,<2' pytest numpy 'pyidi==1.4.0' 'pyuff==2.5.8'
	cd python && VIRTUAL_ENV=$(PYVENV) PATH=$(PYVENV)/bin:$$PATH maturin develop --release -q
	PHASEMAG_BIN=$(abspath $(BIN)) PHASEMAG_REQUIRE_GPU=1 $(PYVENV)/bin/pytest -q python/tests

bench: setup
	$(CARGO) bench

# The 5,000-frame streaming memory check (2-7 minutes on lavapipe), the modes peak-memory
# check (1,000 against 4,000 frames, ≈ 3 minutes) and the Lagrangian field on the full-size
# textured and flat clips (≈ 2 minutes each), and one-sided band crops against symmetric ones
# with the CPU f64 reference (≈ 30 s); not part of make test.
test-long: setup
	PHASEMAG_REQUIRE_GPU=1 $(CARGO) test --release --test suite -- --ignored --nocapture long_stream:: lagrangian::
	PHASEMAG_REQUIRE_GPU=1 $(CARGO) test --release --test suite -- --ignored --nocapture one_sided::
