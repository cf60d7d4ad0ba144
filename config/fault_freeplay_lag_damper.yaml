# freeplay_lag_damper: lag-damper dead band on the lag-hinge rate (paper Table 1 magnitude).
# Run: rotor_sim_node --ros-args --params-file config/fault_freeplay_lag_damper.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [freeplay_lag_damper]
    freeplay_lag_damper.blade: 4
    freeplay_lag_damper.magnitude: 0.5      # fraction of the baseline 1/rev lag-hinge rate, within [0, 2]
