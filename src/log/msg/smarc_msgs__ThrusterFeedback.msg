# Feedback from a thruster driver.
std_msgs/Header header
smarc_msgs/ThrusterRPM rpm
smarc_msgs/ThrusterDC dc
float32 current
float32 torque
