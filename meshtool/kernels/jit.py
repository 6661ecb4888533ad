"""One place that configures numba for meshtool's parallel kernels (import before using them).

numba tries the TBB threading layer first and warns when the installed TBB is too old; meshtool
prefers OpenMP, then numba's own workqueue, so no such warning reaches a user. The layer is
chosen at the first parallel launch, so this only has to run before that.
"""

import numba

numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]
