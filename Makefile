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

demo: $(STAMP)
	$(BIN)/cosim scene $(DEMO_SCENARIO) --plot $(DEMO_OUT)/scene.png
	$(BIN)/cosim run $(DEMO_SCENARIO) --fluid sgn --set fluid.proceed_outside_validity=true \
	  --out $(DEMO_OUT) --overwrite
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
