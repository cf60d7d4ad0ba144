# Sensors of the reference bag dataset (bags/, rotor_make_dataset): "modest" noise, the
# realistic levels of params_noisy_sensors.yaml scaled by 0.15 on every channel, with the
# same +-0.2 % rotor-speed drift (60 s period) and 1 % of the sample instants lost.
# Why lower than params_noisy_sensors.yaml: the three cracks change the tip response by
# ~0.01 in (~0.25 mm) and the loads by a few N; with 1 mm / 50 N noise and the 32 faulted
# revolutions a bag holds (8-revolution averages against a 16-revolution learned
# baseline) they are below the noise and cannot be told apart (rotor_evaluate calls them
# healthy). At these levels every scenario is detectable and isolable (kind and blade)
# from a bag of 48 revolutions, which is what the dataset is for.
# Noise levels (std, SI) against the paper's Table 2 "negligible" thresholds:
#   tip flap/lag 0.15 mm (threshold 0.25 in = 6.35 mm), tip twist 0.15 mrad = 0.0086 deg
#   (0.25 deg), hub force 7.5 N (170 lb = 756 N), hub moment 4.5 N m (2500 lb-in = 282 N m);
#   component loads under 1 % of their vibratory amplitude.
/**/rotor_sim_node:   # any namespace (rcl wildcard)
  ros__parameters:
    noise.tip_flap: 0.00015                 # m
    noise.tip_lag: 0.00015                  # m
    noise.tip_twist: 0.00015                # rad
    noise.hub_force: 7.5                    # N, each component
    noise.hub_moment: 4.5                   # N m, each component
    noise.pitch_link: 7.5                   # N
    noise.lag_damper: 36.0                  # N
    noise.flap_moment_15: 4.5               # N m
    rotor_speed_drift: 0.002                # fraction of Omega (band +-0.2 %)
    rotor_speed_drift_period: 60.0          # s
    drop_probability: 0.01
    seed: 1
