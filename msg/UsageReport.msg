# The usage of one flight (or of a fleet: several flights summed), as rotor_usage writes
# it to a bag (rotor_usage --record OUT). A record type for bags only: the live usage goes
# out as the hums_node "usage" status on /diagnostics (diagnostic_msgs/DiagnosticArray).
# Damage is Miner's sum against the generic S-N curves of config/usage/fatigue.yaml
# (relative numbers: docs/usage.md).

std_msgs/Header header           # stamp: the last load sample counted
string source                    # the bag (or "fleet" for a roll-up)
string mission                   # the mission flown, from the sim's mission status ("" if none)
string regime                    # the regime recognised last
float64 flight_time_s            # time covered by the load samples counted (s)
uint32 revolutions               # flight-condition messages taken (one per revolution)

string[] regimes                 # the regime table's names (rotor_hums.usage.regimes)
float64[] regime_time_s          # time in each regime (s), in the order of regimes
uint32[] regime_revolutions      # revolutions in each regime

string[] joints                  # blade_<k>/<channel> of /rotor/blade_loads
float64[] damage                 # Miner damage fraction per joint (life used at 1)
float64[] damage_per_hour        # damage per flight hour per joint (NaN without flight time)
uint32[] exceedances             # entries above the component's limit load per joint

uint32 flight_messages_skipped   # flight conditions not finite or without rotor speed
uint32 load_samples_skipped      # load samples with a non-finite channel
