# Fresh machine: `make demo` (the main job) and `make test` (the tests) set up .venv themselves.
VENV   ?= .venv
PYTHON ?= python3
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.omx_installed

.PHONY: demo test bench studies venv clean

venv: $(STAMP)

$(STAMP): setup.py setup.cfg package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	# PYTHONWARNINGS: setuptools' editable-install notices are for package authors, not for users of `make`
	PYTHONWARNINGS=ignore $(PY) -m pip install -q --upgrade pip
	PYTHONWARNINGS=ignore $(PY) -m pip install -q -e '.[test]'
	$(PY) -m omx_control.cli.precompile
	touch $(STAMP)

demo: $(STAMP)
	rm -rf demo_out
	$(VENV)/bin/omx_demo --out demo_out

# every study runs (outputs in out/NAME) even when one fails its checks; the target fails if any did
studies: $(STAMP)
	status=0; for s in dynamics table4 closed_loop pelican robustness tracking; do \
	  extra=; if [ $$s = table4 ]; then extra="--gains config/gains"; fi; \
	  $(VENV)/bin/omx_study $$s --output-dir out/$$s $$extra || status=1; \
	done; exit $$status

test: $(STAMP)
	$(PY) -m pytest -q -ra

bench: $(STAMP)
	for b in bench/bench_*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) *.egg-info
