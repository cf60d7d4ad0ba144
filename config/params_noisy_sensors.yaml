# Healthy rotor seen through realistic sensors: Gaussian noise on every measured channel,
# a slow +-0.2 % rotor-speed drift (60 s period) and 1 % of the sample instants lost.
# Combine with a fault file (later files override earlier ones):
#   rotor_sim_node --ros-args --params-file config/params_noisy_sensors.yaml \
#                  --params-file config/fault_torsion_crack.yaml
# Noise levels (std, SI) against the paper's Table 2 "negligible" thresholds:
#   tip flap/lag 1 mm (threshold 0.25 in = 6.35 mm), tip twist 1 mrad = 0.057 deg
#   (0.25 deg), hub force 50 N (170 lb = 756 N), hub moment 30 N m (2500 lb-in = 282 N m);
#   component loads about 5 % of their vibratory amplitude.
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    noise.tip_flap: 0.001                   # m
    noise.tip_lag: 0.001                    # m
    noise.tip_twist: 0.001                  # rad
    noise.hub_force: 50.0                   # N, each component
    noise.hub_moment: 30.0                  # N m, each component
    noise.pitch_link: 50.0                  # N
    noise.lag_damper: 240.0                 # N
    noise.flap_moment_15: 30.0              # N m
    rotor_speed_drift: 0.002                # fraction of Omega (band +-0.2 %)
    rotor_speed_drift_period: 60.0          # s
    drop_probability: 0.01
    seed: 1
