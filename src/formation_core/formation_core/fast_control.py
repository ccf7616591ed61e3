"""The loops of :mod:`formation_core.control_kernels` compiled with numba, for large N.

Compiled once per machine (``cache=True`` keeps the machine code beside
``control_kernels.py``). Importing numba costs a process ~0.3 s and ~90 MB, so only the
in-process engine uses these; the nodes evaluate a few rows and run the plain loops.
"""

from numba import njit

from formation_core import control_kernels

attitude = njit(cache=True, fastmath=False)(control_kernels.attitude)
tilt_chain = njit(cache=True, fastmath=False)(control_kernels.tilt_chain)
commands = njit(cache=True, fastmath=False)(control_kernels.commands)
consensus_w = njit(cache=True, fastmath=False)(control_kernels.consensus_w)
disagreement = njit(cache=True, fastmath=False)(control_kernels.disagreement)
predict = njit(cache=True, fastmath=False)(control_kernels.predict)
