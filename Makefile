# Waldo: `make demo` and `make test` each install what they need first.
VENV   ?= .venv
PY     := $(VENV)/bin/python
PYTHON ?= python3
STAMP  := $(VENV)/.installed

.PHONY: demo test bench deps apt venv ldraw clean

deps: apt venv ldraw

apt:
	@sh tools/install-apt.sh

venv: $(STAMP)

# The LDraw part library (LDRAWDIR, /usr/share/ldraw, or Debian's ldraw-parts unpacked into the venv without
# root); when it cannot be had, say so and go on: pictures then fall back to schematic boxes.
ldraw: $(STAMP)
	@sh tools/install-ldraw.sh $(VENV)/share/ldraw >/dev/null || echo "waldo: going on without the LDraw library (schematic pictures only)" >&2

$(STAMP): requirements.txt requirements-dev.txt requirements-nodeps.txt pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || { echo "waldo needs Python >= 3.11 (found $$($(PYTHON) --version))" >&2; exit 1; }
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt -r requirements-dev.txt
	$(PY) -m pip install -q --no-deps -r requirements-nodeps.txt
	$(PY) -m pip install -q --no-deps -e .
	@touch $@

demo: deps
	@$(PY) -m waldo.assist.demo

test: deps
	$(PY) -m pytest -q -n 2 --dist loadgroup

bench: deps
	$(PY) bench/mapping.py
	$(PY) bench/ev3.py
	$(PY) bench/blender.py
	$(PY) bench/follow.py
	$(PY) bench/tracking.py
	$(PY) bench/overlay.py
	$(PY) bench/body.py
	$(PY) bench/body_occlusion.py
	$(PY) bench/speech.py
	$(PY) bench/ldraw.py
	$(PY) bench/assist.py
	$(PY) bench/lego.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis build *.egg-info
