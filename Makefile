# The two set-up commands: `make demo` and `make test`.  Both create or refresh .venv first.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-requirements

.PHONY: demo test bench extension clean

$(STAMP): requirements.txt
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else "error: bpy 5.0 needs Python 3.11; set PYTHON=")'
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	@# `import rebar_synth` resolves to this checkout: the repo root is the package.
	mkdir -p $(VENV)/src && ln -sfn "$(CURDIR)" $(VENV)/src/rebar_synth
	echo "$(CURDIR)/$(VENV)/src" > "$$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/rebar_synth_checkout.pth"
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m rebar_synth sample --layout slab --seed 0 --mode sfm-mvs --views 48 --resolution 480x360 --apriltag-mm 80 --out out/demo

test: $(STAMP)
	$(PY) -m pytest

bench: $(STAMP)
	$(PY) -m rebar_synth bench

extension: $(STAMP)
	$(PY) scripts/build_extension.py

clean:
	rm -rf $(VENV) dist wheels out
