# Two entry points on a fresh Debian machine: `make demo` and `make test`.
# Both create the virtual environment in .venv and install the project into it first.

PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
DEMO_SCENARIO := scenarios/paper-caisson.toml
DEMO_OUT := out/paper-caisson

.PHONY: venv demo test lint clean

$(STAMP): pyproject.toml
	@$(PY) -m venv $(VENV) 2>/dev/null || { \
	  echo "python3 -m venv failed: installing python3-venv (Debian)"; \
	  apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y python3-venv && \
	  $(PY) -m venv $(VENV); }
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@echo "compiling the numba kernels (DDA, SGN) into their cache, once: about a minute"
	@d=$$(mktemp -d) && $(BIN)/cosim run $(DEMO_SCENARIO) --fluid sgn --no-progress \
	  --set fluid.proceed_outside_validity=true \
	  --set coupling.duration_s=0.05 --set contact.cohesion_Pa=2e6 \
	  --set contact.tensile_strength_Pa=0.7e6 --out $$d/warm-up > $$d/log 2>&1 \
	  || { cat $$d/log; rm -rf $$d; exit 1; }; rm -rf $$d
	@touch $(STAMP)

venv: $(STAMP)

# make demo: the paper scenario with the fluid model `auto` picks (OpenFOAM: the reduced
# models neglect the overtopping that loads the armour units behind the caisson), at the
# coarse resolution; Debian's openfoam is installed first when missing (as root).
# make demo FLUID=sgn: the quick reduced run (SGN, overtopping neglected, run anyway).
FLUID ?= auto
ifeq ($(FLUID),sgn)
DEMO_SETS := --set fluid.proceed_outside_validity=true
else ifeq ($(FLUID),analytic)
DEMO_SETS := --set fluid.proceed_outside_validity=true
else
# interFoam on every core that has 8,000 cells to work on (both, on 2 cores: the coarse
# paper mesh has about 24,000)
DEMO_SETS := --set fluid.resolution=coarse --set 'fluid.processes="auto"'
endif

demo: $(STAMP)
	@if [ "$(FLUID)" != sgn ] && [ "$(FLUID)" != analytic ] && ! command -v interFoam >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "demo: installing Debian's openfoam (about 15 s, 500 MB)"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq openfoam >/dev/null; \
	  else \
	    echo "demo: OpenFOAM (interFoam) is missing and this user cannot install it:"; \
	    echo "      run 'sudo apt-get install -y openfoam' (Debian), or 'make demo FLUID=sgn' for the reduced model"; \
	    exit 1; \
	  fi; \
	fi
	$(BIN)/cosim scene $(DEMO_SCENARIO) --plot $(DEMO_OUT)/scene.png
	$(BIN)/cosim run $(DEMO_SCENARIO) --fluid $(FLUID) --out $(DEMO_OUT) --overwrite $(DEMO_SETS)
	$(BIN)/cosim report $(DEMO_OUT)/run.mcap --out $(DEMO_OUT)/report
	@echo
	@echo "demo: scene drawing   $(DEMO_OUT)/scene.png"
	@echo "      run log (MCAP)  $(DEMO_OUT)/run.mcap   (cosim inspect $(DEMO_OUT)/run.mcap)"
	@echo "      summary         $(DEMO_OUT)/summary.json"
	@echo "      plots           $(DEMO_OUT)/report/*.png"

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) out build *.egg-info .pytest_cache .ruff_cache
