# freeplay_pitch_control: pitch-link dead band (symmetric) (paper Table 1 magnitude).
# Run: rotor_sim_node --ros-args --params-file config/fault_freeplay_pitch_control.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [freeplay_pitch_control]
    freeplay_pitch_control.blade: 2
    freeplay_pitch_control.magnitude: 0.15  # deg, within [0, 2]
