# stiffness_defect: all stiffnesses reduced over 7.7 % of the radius (paper Table 1 magnitude).
# Run: rotor_sim_node --ros-args --params-file config/fault_stiffness_defect.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [stiffness_defect]
    stiffness_defect.blade: 1
    stiffness_defect.magnitude: 0.25        # fraction lost, within [0, 0.95] (what the solver converges for)
    stiffness_defect.location: 0.5          # x/R of the damaged segment's centre
