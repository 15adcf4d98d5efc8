# Thruster duty cycle.
float32 dc
