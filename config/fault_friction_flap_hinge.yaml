# friction_flap_hinge: Coulomb friction moment at the flap hinge (paper Table 1 magnitude).
# Run: rotor_sim_node --ros-args --params-file config/fault_friction_flap_hinge.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [friction_flap_hinge]
    friction_flap_hinge.blade: 2
    friction_flap_hinge.magnitude: 300.0    # N m, within [0, 1000] (what the solver converges for)
