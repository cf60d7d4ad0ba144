# A verdict of the rotor HUMS (fault isolation), as logged to a bag
# (hums_node feature_log:=<path>) or produced by rotor_evaluate. A record type for bags
# only: live verdicts go out as diagnostic_msgs/DiagnosticArray on /diagnostics.

# kind when no change is above the detection rule:
string KIND_HEALTHY = healthy
# kind while no verdict is possible (learning, stale, no fault map):
string KIND_UNKNOWN = unknown

# Monitor states (the HUMS verdict states; string constants take no trailing comment).
string STATE_WAITING = waiting
string STATE_LEARNING = learning
string STATE_AVERAGING = averaging
string STATE_HEALTHY = healthy
string STATE_FAULT = fault
string STATE_POOR_MATCH = poor_match
string STATE_STALE = stale

std_msgs/Header header           # stamp: last sample of the newest revolution averaged
string state                     # STATE_*
uint8 level                      # diagnostic_msgs/DiagnosticStatus level: 0 OK 1 WARN 2 ERROR 3 STALE

string kind                      # KIND_HEALTHY, KIND_UNKNOWN, a fault kind (rotor_sim faults), an ambiguity group "kind_a|kind_b" or several faults "kind_a:1 & kind_b:3"
uint8[] blades                   # blade(s) carrying the fault(s), 1..Nb (empty when healthy)
float64 magnitude                # estimated fault magnitude in unit (NaN when healthy)
string unit                      # unit of magnitude (the fault kind's, e.g. "fraction of GJ")
float64 confidence               # probability of kind + blades among the candidates, [0, 1]
string runner_up_kind            # second most likely candidate ("" if none)
uint8[] runner_up_blades
float64 runner_up_confidence     # [0, 1]
float64 match_residual           # relative residual of the best match, unexplained share of the change, [0, 1]
bool poor_match                  # true when match_residual exceeds the poor-match threshold
uint32 changes_detected          # channel x harmonic entries above the detection rule

uint32 revolution                # newest revolution included
uint32 revolutions_averaged      # revolutions in the averaging window
string baseline_source           # learned | model | file:<path>
string message                   # one-line human-readable summary (the DiagnosticStatus message)
