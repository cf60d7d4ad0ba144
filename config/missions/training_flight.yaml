# A training sortie: ground run, hover, climb, the three level-flight bands with a pull-up
# in each, deceleration to hover and back on deck. Load with rotor_sim.mission.load_mission.
# The model flies steady conditions only: the climb and the pull-ups are C_T/sigma
# excursions at constant advance ratio (a density change at constant weight, not a load
# factor: their blade loads do not rise), the ground run is the lowest C_T/sigma the trim
# accepts at mu 0 (see the rotor_sim.mission module docstring and docs/usage.md).
name: training_flight
description: >-
  Training sortie: ground run, hover, climb, level flight at mu 0.15, 0.25 and 0.35 with a
  pull-up in each band, deceleration, hover, landing (18 min); a pitch-control freeplay on
  blade 2 appears in cruise at 540 s.
segments:
  - hold: {duration_s: 120, advance_ratio: 0.0, thrust_coefficient_over_solidity: 0.05, regime: ground}
  - hold: {duration_s: 60, advance_ratio: 0.0, thrust_coefficient_over_solidity: 0.072, regime: hover}
  - ramp: {duration_s: 20, to: {advance_ratio: 0.15}}
  - hold: {duration_s: 60, advance_ratio: 0.15, thrust_coefficient_over_solidity: 0.092, regime: climb}
  - hold: {duration_s: 120, advance_ratio: 0.15, thrust_coefficient_over_solidity: 0.0726, regime: level_low}
  - hold: {duration_s: 6, advance_ratio: 0.15, thrust_coefficient_over_solidity: 0.11, regime: manoeuvre}
  - hold: {duration_s: 60, advance_ratio: 0.15, thrust_coefficient_over_solidity: 0.0726, regime: level_low}
  - ramp: {duration_s: 15, to: {advance_ratio: 0.25}}
  - hold: {duration_s: 180, advance_ratio: 0.25, thrust_coefficient_over_solidity: 0.0726, regime: level_mid}
  - hold: {duration_s: 6, advance_ratio: 0.25, thrust_coefficient_over_solidity: 0.11, regime: manoeuvre}
  - hold: {duration_s: 60, advance_ratio: 0.25, thrust_coefficient_over_solidity: 0.0726, regime: level_mid}
  - ramp: {duration_s: 15, to: {advance_ratio: 0.35}}
  - hold: {duration_s: 120, advance_ratio: 0.35, thrust_coefficient_over_solidity: 0.0726, regime: level_high}
  - hold: {duration_s: 5, advance_ratio: 0.35, thrust_coefficient_over_solidity: 0.11, regime: manoeuvre}
  - hold: {duration_s: 60, advance_ratio: 0.35, thrust_coefficient_over_solidity: 0.0726, regime: level_high}
  - ramp: {duration_s: 40, to: {advance_ratio: 0.0}}
  - hold: {duration_s: 60, advance_ratio: 0.0, thrust_coefficient_over_solidity: 0.072, regime: hover}
  - hold: {duration_s: 60, advance_ratio: 0.0, thrust_coefficient_over_solidity: 0.05, regime: ground}
faults:
  - {at_s: 540, fault: freeplay_pitch_control, blade: 2, magnitude: 0.5}
