# sandflow — developer entry points. `make demo` and `make test` work on a fresh machine
# (Python 3.11, pip, gcc): they create .venv and install the package into it first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test validate bench clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	@$(BIN)/python -c "import imageio_ffmpeg" 2>/dev/null || $(BIN)/pip install --quiet -e ".[render]"
	$(BIN)/sandflow run scenes/collapse_2d.toml --out runs/demo
	$(BIN)/sandflow preview runs/demo
	$(BIN)/sandflow render runs/demo
	@echo "demo: frames in runs/demo/frames, preview at runs/demo/preview.png,"
	@echo "      images in runs/demo/render, movie at runs/demo/movie.mp4"

# the suite on TEST_WORKERS processes (pytest-xdist), whole files per process so that a file's
# shared fixtures run once; TEST_WORKERS=0 runs it in this process
TEST_WORKERS ?= 2
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile tests

# slow (about an hour on 2 cores): writes docs/validation/README.md and its plots;
# e.g. make validate VALIDATE_ARGS="--quick" or VALIDATE_ARGS="--only repose --reuse";
# VALIDATE_ARGS="--workers 2" runs the cases in parallel on Dask (or --scheduler tcp://HOST:8786)
validate: $(STAMP)
	$(BIN)/python -m validation.run_all $(VALIDATE_ARGS)

# benchmark suite (issue 6; benchmarks/README.md): the 3D cases are slow today, e.g.
# make bench BENCH_ARGS="--quick" or BENCH_ARGS="--cases collapse_2d_256x128 --steps 3"
bench: $(STAMP)
	$(BIN)/python benchmarks/suite.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) runs
