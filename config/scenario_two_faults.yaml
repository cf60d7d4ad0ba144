# two_faults: chordwise_imbalance on blade 2 and friction_pitch_control on blade 4 at once,
# both at the paper's Table 1 magnitudes (the reference dataset's `two_faults` bag switches
# them in together after its healthy revolutions).
# Run: rotor_sim_node --ros-args --params-file config/scenario_two_faults.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [chordwise_imbalance, friction_pitch_control]
    chordwise_imbalance.blade: 2
    chordwise_imbalance.magnitude: 1.0        # lb moved, within [0, 1]
    friction_pitch_control.blade: 4
    friction_pitch_control.magnitude: 300.0   # N m, within [0, 500]
