# compound_crack: EI_flap, EI_lag and GJ reduced over 1 % of the radius (paper Table 1 magnitude).
# Run: rotor_sim_node --ros-args --params-file config/fault_compound_crack.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [compound_crack]
    compound_crack.blade: 2
    compound_crack.magnitude: 0.25          # fraction lost, within [0, 0.99]
    compound_crack.location: 0.5            # x/R of the damaged segment's centre
