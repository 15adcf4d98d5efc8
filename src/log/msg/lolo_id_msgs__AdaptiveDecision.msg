# A decision of lolo-id's adaptive controller (record --adaptive): at each redesign of one
# loop, whether the new gains were applied, refused (and why) or the last good set restored.
uint8 OUTCOME_APPLIED=0
uint8 OUTCOME_REFUSED=1
uint8 OUTCOME_REVERTED=2
std_msgs/Header header
string loop_name
uint8 outcome
string outcome_name
string reason
# Persistent-excitation measure: the largest relative standard error (1 sigma) of the
# continuous estimates the redesign uses (updates need it below max_relative_std_err).
float64 relative_std_err
# Prediction-error variance of the last update's model over its value at the update (NaN: none).
float64 prediction_error_ratio
# Continuous estimates (projected): speed/heading K, T (s); pitch K, a1 (s), a2 (s^2).
string[] parameter_names
float64[] parameters
# The loop's gains flown after the decision.
float64 kp
float64 ki
float64 kd
float64 setpoint_weight
float64 gain_margin_db
float64 phase_margin_deg
