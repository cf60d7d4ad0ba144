# track_split: pitch setting of two opposite blades raised (paper Table 1 magnitude).
# Run: rotor_sim_node --ros-args --params-file config/fault_track_split.yaml
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    faults: [track_split]
    track_split.blades: [1, 3]              # two opposite blades: [1, 3] or [2, 4]
    track_split.magnitude: 0.635            # deg, within [-3, 3]
