"""servonav: localization-free visual navigation from a prior model of the scene.

The Servo Navigation Architecture (SNA), its photometric instantiation (PNS) and Photometric
Teach & Repeat (PT&R), after Rodriguez Martinez (2020).
"""

import os as _os

# The servo loop's linear algebra is a chain of small, memory-bound products (Lᵀe over N pixels, 6x6
# solves): threaded BLAS only adds synchronisation, and costs up to 10x per iteration when the cores
# are busy. servonav parallelises across positioning tasks (processes) instead. Set the variables
# yourself before importing servonav (or NumPy) to override.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
if "numpy" in __import__("sys").modules and _os.environ.get("OPENBLAS_NUM_THREADS") == "1":
    # NumPy came first and already started its BLAS threads: limit them now.
    from threadpoolctl import threadpool_limits as _limits

    _limits(1, user_api="blas")

__version__ = "0.1.0"
