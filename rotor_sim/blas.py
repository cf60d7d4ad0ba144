"""One BLAS thread for the analysis (threadpoolctl; no ROS, no import-time side effect).

The trims are many small dense solves (~100 x 100 to 336 x 336): OpenBLAS's own threads
only oversubscribe a small machine. Measured on 2 cores: a fault re-trim 3-7x slower with
OpenBLAS threads on (1.6-2.9 s instead of 0.4 s). The console tools and the nodes call
:func:`limit_blas_threads` at start; library users decide for themselves.
"""
from __future__ import annotations


def limit_blas_threads(n: int = 1):
    """Cap the BLAS thread pools of this process at ``n`` threads.

    Returns the ``threadpoolctl`` limiter, or ``None`` when threadpoolctl is missing (the
    limit is a speed matter only).
    """
    # Both OpenBLAS copies (numpy's and scipy's) must be loaded before the limit is set:
    # threadpoolctl limits the libraries loaded at the time of the call only. Imported
    # here, not at module level: importing this module must not cost scipy's import
    # (the sim node's start-up imports it only when it needs the physics).
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return None
    return threadpool_limits(limits=int(n), user_api="blas")
