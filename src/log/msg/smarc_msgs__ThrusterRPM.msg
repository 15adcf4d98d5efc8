# Thruster speed, as commanded or measured.
int32 rpm
