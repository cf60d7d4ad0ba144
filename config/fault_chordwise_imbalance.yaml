# chordwise_imbalance: aft 1-lb tip balance weight moved to the forward position (paper Table 1 magnitude).
# Run: rotor_sim_node --ros-args --params-file config/fault_chordwise_imbalance.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [chordwise_imbalance]
    chordwise_imbalance.blade: 2
    chordwise_imbalance.magnitude: 1.0      # lb moved, within [0, 1]
