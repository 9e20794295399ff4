"""Trifocal-tensor geometry as an HTTP service (see docs/conventions.md)."""

import os

__version__ = "1.0.0"

# One BLAS thread per process unless the environment says otherwise (numpy reads these when it
# is first imported, which the service does after this package). The core's matrix products
# are short, and OpenBLAS's second thread spins on a CPU of its own beside them: measured in
# one process, a check with the distance of 10,000 tensors took 97 ms with either setting, and
# 192 ms of CPU with two threads against 98 with one, CPU that another worker or the client
# on the same machine then lacks.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")
