# Two commands do all the set-up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
STAMP  := $(VENV)/.installed

.PHONY: venv run test bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	# torch first, pinned: the CPU wheel on disk; an unpinned torch would pull a CUDA build.
	$(PIP) install --quiet torch==2.13.0
	$(PIP) install --quiet -e '.[all]'
	touch $(STAMP)

venv: $(STAMP)

# The main job, with no data: a short version of `--preset quick` (a small multi-action S-RNN, every action drawn
# equally often, residual output, trained on its own predictions, the best validation weights kept) on the
# synthetic Human3.6M source (a few CPU minutes), then the forecasting table against the zero-velocity baseline
# (the run folder means its best.pt).
# Re-running continues from runs/make-run (--resume), so a finished run only re-evaluates.
MOCAP_RUN := runs/make-run
run: $(STAMP)
	$(VENV)/bin/srnn train --task mocap --synthetic --preset quick --iterations 200 --validate-every 50 \
	  --checkpoint-every 50 --out $(MOCAP_RUN)/srnn --resume
	$(VENV)/bin/srnn evaluate --task mocap --synthetic --predictor zero-velocity \
	  --predictor srnn=$(MOCAP_RUN)/srnn

test: $(STAMP)
	# one BLAS thread: the suite shares a small machine and multi-threaded OpenBLAS stalls against torch there
	OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q -p no:cacheprovider

bench: $(STAMP)
	$(PY) benchmarks/forward_throughput.py

clean:
	rm -rf $(VENV) build *.egg-info
