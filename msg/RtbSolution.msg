# A rotor track-and-balance (RTB) solution: what was measured in each regime of one
# measurement set, the recommended per-blade adjustments and their predicted outcome, as
# logged to a bag (rtb_node solution_log:=<path>, rotor_rtb bag --output). A record type for
# bags only: the live solution goes out as diagnostic_msgs/DiagnosticArray on /diagnostics.
#
# Layout: R regimes, V vibration channels, B blades, T adjustment kinds. Tables are
# row-major: regime x channel (index r * V + v), regime x blade (r * B + b), kind x blade
# (t * B + b). Units as in fielded RTB practice, in the field names: vibration in in/s
# (1/rev velocity phasor magnitude, phase in rad of x(psi) ~ Re(c exp(i psi)) with psi the
# blade-1 azimuth, rotor_hums.rtb.sensors), track and lead/lag in inches relative to the
# blade mean, adjustments in the unit of their kind (adjustment_units).

# state of the solution
string STATE_WITHIN_LIMITS = within_limits
string STATE_ADJUST = adjust
string STATE_OUT_OF_REACH = out_of_reach

std_msgs/Header header           # stamp: last sample of the newest revolution of the set
string state                     # STATE_*
uint8 level                      # diagnostic_msgs/DiagnosticStatus level: 0 OK 1 WARN 2 ERROR
uint32 solution_number           # 1, 2, ... per node / tool run

string[] regimes                 # R regime names, in flight order
float64[] advance_ratio          # R: flight speed / tip speed
float64[] thrust_coefficient_over_solidity   # R: C_T/sigma
uint32 revolutions_per_regime    # complete revolutions averaged in each regime
string[] vibration_channels      # V: vertical (A+B), roll (A-B)
uint8 n_blades                   # B

float64[] vibration_measured_ips           # R*V: 1/rev magnitude, in/s
float64[] vibration_measured_phase_rad     # R*V
float64[] vibration_predicted_ips          # R*V: after the recommended adjustments
float64[] vibration_predicted_phase_rad    # R*V
float64[] track_measured_in                # R*B: steady tip height minus the blade mean, in
float64[] track_predicted_in               # R*B
float64[] lead_lag_measured_in             # R*B: steady tip lead minus the blade mean, in
float64[] lead_lag_predicted_in            # R*B
float64[] track_split_measured_in          # R: highest minus lowest blade, in
float64[] track_split_predicted_in         # R

string[] adjustment_kinds        # T: rotor_sim.adjustments kinds (pitch_link, trim_tab, balance_weight)
string[] adjustment_units        # T: flat, deg, lb
float64[] adjustments            # T*B: recommended change of each blade, in the kind's unit
int32[] adjustment_steps         # T*B: the same in the kind's discrete steps
float64[] installed              # T*B: totals installed on the rotor when the set was
                                 # measured (the per-blade limits apply to installed + adjustments)

float64 vibration_limit_ips      # acceptance limits the solution is judged by
float64 track_split_limit_in
bool within_limits_measured      # every regime within the limits before adjusting
bool within_limits_predicted     # ... and after the recommended adjustments (predicted)
float64 confidence               # probability that the adjusted rotor meets the limits, [0, 1]
float64 residual                 # weighted residual after, in acceptance limits
float64 initial_residual         # the same before adjusting
string message                   # one-line human-readable summary (the DiagnosticStatus message)
