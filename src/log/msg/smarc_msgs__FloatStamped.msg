# A stamped float, e.g. a control surface angle.
std_msgs/Header header
float32 data
