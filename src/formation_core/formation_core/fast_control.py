"""The loops of :mod:`formation_core.control_kernels` compiled with numba, for large N.

Compiled once per machine (``cache=True`` keeps the machine code beside
``control_kernels.py``). Importing numba costs a process ~0.3 s and ~90 MB, so only the
in-process engine uses these; the nodes evaluate a few rows and run the plain loops.
The array kernels call the row functions by their global names, so each is compiled
against the compiled row functions (numba resolves a function's globals when it compiles).
"""

import types

from numba import njit

from formation_core import control_kernels

ROW_FUNCTIONS = ('attitude_row', 'tilt_row', 'consensus_w_row', 'command_row', 'edge_yaw_term',
                 'edge_predict')

_namespace = dict(vars(control_kernels))
for _name in ROW_FUNCTIONS:
    _namespace[_name] = njit(cache=True, fastmath=False)(getattr(control_kernels, _name))


def _compiled(name: str):
    plain = getattr(control_kernels, name)
    bound = types.FunctionType(plain.__code__, _namespace, plain.__name__, plain.__defaults__,
                               plain.__closure__)
    bound.__qualname__, bound.__module__ = plain.__qualname__, plain.__module__
    return njit(cache=True, fastmath=False)(bound)


attitude = _compiled('attitude')
tilt_chain = _compiled('tilt_chain')
commands = _compiled('commands')
consensus_w = _compiled('consensus_w')
disagreement = _compiled('disagreement')
predict = _compiled('predict')
