# manufacturing_defect: all stiffnesses reduced over the whole span (paper Table 1 magnitude).
# Run: rotor_sim_node --ros-args --params-file config/fault_manufacturing_defect.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [manufacturing_defect]
    manufacturing_defect.blade: 3
    manufacturing_defect.magnitude: 0.03    # fraction lost, within [0, 0.5]
