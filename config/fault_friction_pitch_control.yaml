# friction_pitch_control: Coulomb friction moment at the pitch bearing (paper Table 1 magnitude).
# Run: rotor_sim_node --ros-args --params-file config/fault_friction_pitch_control.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [friction_pitch_control]
    friction_pitch_control.blade: 4
    friction_pitch_control.magnitude: 300.0 # N m, within [0, 500] (what the solver converges for)
