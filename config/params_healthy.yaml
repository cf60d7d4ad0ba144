# Healthy SH-60 rotor at the paper's flight condition, noiseless, wall-clock time.
# Run: rotor_sim_node --ros-args --params-file config/params_healthy.yaml
# (every value here is the default; the file lists the main knobs in one place)
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    advance_ratio: 0.3                      # flight speed / tip speed (725 ft/s)
    thrust_coefficient_over_solidity: 0.0726
    samples_per_rev: 64                     # 275.6 Hz per topic at 27.05 rad/s
    publish_clock: false                    # wall-clock time
    real_time_factor: 1.0
    faults: []                              # no faults; [''] and ['none'] mean the same (also for ros2 param load)
