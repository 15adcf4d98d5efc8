# True actuator states of the lolo-id simulator.
std_msgs/Header header
float64 thruster1_rpm
float64 thruster2_rpm
float64 rudder_rad
float64 rudder_rate_rad_s
float64 elevator_rad
float64 elevator_rate_rad_s
