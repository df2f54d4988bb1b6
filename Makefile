# The two set-up commands: `make demo` and `make test`.  Both create or refresh .venv first.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-requirements

.PHONY: demo test bench extension interop clean

$(STAMP): requirements.txt
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else "error: bpy 5.0 needs Python 3.11; set PYTHON=")'
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	@# `import rebar_synth` resolves to this checkout: the repo root is the package.
	mkdir -p $(VENV)/src && ln -sfn "$(CURDIR)" $(VENV)/src/rebar_synth
	echo "$(CURDIR)/$(VENV)/src" > "$$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/rebar_synth_checkout.pth"
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m rebar_synth sample --layout slab --seed 0 --mode sfm-mvs --resolution 480x360 --apriltag-mm 80 --out out/demo

# Each test file runs whole in one of two workers: its module fixtures (a rendered sample) are made once.
# The slowest files start first (tests/conftest.py), so that both workers finish together.
test: $(STAMP)
	$(PY) -m pytest -n 2 --dist loadfile --no-loadscope-reorder

bench: $(STAMP)
	$(PY) -m rebar_synth bench

# mmdet3d's own dataset class reads a tiny dataset (issue 14).  mmdet3d 1.4 needs torch and mmcv built
# with its ops (about 10 min from source on 2 cores), which do not sit beside bpy's numpy: its own venv.
INTEROP := .venv-interop
INTEROP_STAMP := $(INTEROP)/.installed
$(INTEROP_STAMP):
	$(PYTHON) -m venv $(INTEROP)
	$(INTEROP)/bin/pip install --quiet --disable-pip-version-check torch==2.13.0 numpy==1.26.4
	$(INTEROP)/bin/pip install --quiet --disable-pip-version-check "setuptools<70" wheel ninja mmengine==0.10.7
	MAX_JOBS=2 MMCV_WITH_OPS=1 $(INTEROP)/bin/pip install --quiet --disable-pip-version-check --no-build-isolation mmcv==2.1.0
	$(INTEROP)/bin/pip install --quiet --disable-pip-version-check --no-deps mmdet==3.3.0 mmdet3d==1.4.0 lyft_dataset_sdk==0.0.8 nuscenes-devkit==1.2.0
	$(INTEROP)/bin/pip install --quiet --disable-pip-version-check numpy==1.26.4 six addict yapf rich termcolor tqdm \
		pyquaternion terminaltables shapely pycocotools scipy matplotlib plyfile trimesh numba pandas \
		opencv-python-headless==4.11.0.86
	touch $(INTEROP_STAMP)

interop: $(STAMP) $(INTEROP_STAMP)
	rm -rf out/interop
	$(PY) -m rebar_synth dataset --layout slab --count 3 --seed 0 --mode depth --no-images --views 6 \
		--resolution 160x120 --param bars_x=4 --param bars_y=4 --split 0.67 --out out/interop
	$(INTEROP)/bin/python scripts/interop_mmdet3d.py out/interop

extension: $(STAMP)
	$(PY) scripts/build_extension.py

clean:
	rm -rf $(VENV) $(INTEROP) dist wheels out
