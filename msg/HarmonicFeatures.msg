# Per-revolution harmonic features of the rotor HUMS: one record per analysed (averaged)
# revolution, as logged to a bag (hums_node feature_log:=<path>) or exported by
# rotor_evaluate. A record type for bags only: live topics use standard types.
#
# Layout: C channels x H harmonics, row-major (index = c * H + h), every float64[] /
# int8[] table below has C * H entries. SI units (m, rad, N, N m); phases in rad.
# Harmonic convention (rotor_sim.harmonics, rotor_hums.harmonic_fit):
#   x(psi) = M_0 + sum_n M_n cos(n psi - phi_n),  M_n >= 0 for n >= 1,
# psi the azimuth of the channel's own blade (psi_k = psi_1 + 2 pi (k-1)/Nb) for blade
# channels and the blade-1 azimuth (the tach) for hub channels. M_0 is the signed mean,
# phi_0 = 0.

# Classes of a change (paper Table 2, converted to SI).
int8 CLASS_NOT_APPLICABLE = -1   # phase of a harmonic absent in baseline or now
int8 CLASS_NEGLIGIBLE = 0
int8 CLASS_MODERATE = 1
int8 CLASS_SIGNIFICANT = 2

std_msgs/Header header           # stamp: last sample of the revolution; frame_id: rotor_hub
uint32 revolution                # revolution count of blade 1 since the stream started
uint32 revolutions_averaged      # revolutions in the average ending here (1 = this one)
float64 rotor_speed              # mean rotor speed over the revolution, rad/s
uint32 samples                   # samples fitted in this revolution (after drops)

string[] channels                # C names: blade_<k>/tip_flap ... hub_fx ... hub_mz
string[] units                   # C SI units: m, rad, N, N m
uint8[] channel_blades           # C: blade number 1..Nb of a blade channel, 0 for hub
uint8[] harmonics                # H harmonic orders, 0..8 (0 = steady, n = n/rev)

float64[] magnitudes             # C*H: M_n of the averaged revolution(s), SI
float64[] phases                 # C*H: phi_n, rad in (-pi, pi]
float64[] magnitude_std          # C*H: standard error of M_n (noise), SI; empty if unknown

string baseline_source           # learned | model | file:<path> | none
bool baseline_ready              # false while the baseline is still being learned
float64[] baseline_magnitudes    # C*H: baseline M_n, SI (empty while not ready)
float64[] baseline_phases        # C*H: baseline phi_n, rad
float64[] delta_magnitudes       # C*H: M_n(now) - M_n(baseline), SI (steady: signed means)
float64[] delta_phases           # C*H: phi_n(now) - phi_n(baseline), rad in (-pi, pi]
int8[] magnitude_classes         # C*H: CLASS_* of delta_magnitudes
int8[] phase_classes             # C*H: CLASS_* of delta_phases (-1 where not graded)
