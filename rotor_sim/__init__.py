"""SH-60 main-rotor aeroelastic analysis (numpy/scipy only, no ROS imports)."""
import os as _os

# The analysis is many small dense solves (~100 x 100): BLAS threads only oversubscribe a
# small machine (measured on 2 cores: a fault re-trim 3-7x slower with OpenBLAS threads on).
# Effective when this package is imported before numpy (console scripts, pytest conftest);
# an explicit setting by the user wins. rotor_sim_node.limit_blas_threads covers the rest.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
