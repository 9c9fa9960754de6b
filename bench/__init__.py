"""Benchmarks (`make bench`). Speeds are measured on one core: numpy's BLAS takes one thread
(set here, before numpy loads), as torch does where the benchmarks say so."""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
