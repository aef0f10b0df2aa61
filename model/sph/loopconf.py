"""What every compiled SPH loop shares: the threading layer, the parameter vector's layout, fastmath flags.

Imported before any parallel loop is compiled (the threading layer is chosen at the first
parallel launch).
"""

from __future__ import annotations

import math
import os

import numba

# numba's default threading layer here is OpenMP (GNU); on a shared, oversubscribed machine its
# threads wait at every barrier for a partner the scheduler has parked, and two threads ran 5x
# slower than one. The workqueue layer measured 2.3x one thread there (bench_sph, load ~10).
# It must not be entered by two Python threads at once: model.sph.solver serialises its runs.
# NUMBA_THREADING_LAYER in the environment still decides, and nothing else in fieldlog runs
# parallel numba code, so the choice touches only this model.
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"

SQRT3 = math.sqrt(3.0)
# indices into the float parameter vector of the compiled step
P_H, P_DX, P_DT, P_GX, P_GY, P_AV_A, P_AV_B, P_AS_EPS, P_AS_N, P_WDP, P_DAMP, P_CELL, P_X0, P_Y0, P_VOLB, \
    P_RHOB, P_SKIN = range(17)
N_PARAMS = 17
# no zero-division checks (numpy error model) and reassociation/FMA (fastmath without NaN/inf
# assumptions, which the divergence check relies on): measured 1.3x on the particle loops
FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}
DET_MIN = 0.25          # below it the correction matrix is too ill-conditioned (a nearly isolated particle)
