# torsion_crack: GJ reduced over 1 % of the radius (paper Table 1 magnitude).
# Run: rotor_sim_node --ros-args --params-file config/fault_torsion_crack.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [torsion_crack]
    torsion_crack.blade: 3
    torsion_crack.magnitude: 0.25           # fraction of GJ lost, within [0, 0.99]
    torsion_crack.location: 0.5             # x/R of the damaged segment's centre
