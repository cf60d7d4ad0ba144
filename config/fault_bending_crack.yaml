# bending_crack: EI_lag reduced over 1 % of the radius (paper Table 1 magnitude).
# Run: rotor_sim_node --ros-args --params-file config/fault_bending_crack.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [bending_crack]
    bending_crack.blade: 4
    bending_crack.magnitude: 0.5            # fraction of EI_lag lost, within [0, 0.99]
    bending_crack.location: 0.5             # x/R of the damaged segment's centre
