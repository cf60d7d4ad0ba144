# friction_lag_hinge: Coulomb friction moment at the lag hinge (paper Table 1 magnitude).
# Run: rotor_sim_node --ros-args --params-file config/fault_friction_lag_hinge.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [friction_lag_hinge]
    friction_lag_hinge.blade: 3
    friction_lag_hinge.magnitude: 300.0     # N m, within [0, 5000]
