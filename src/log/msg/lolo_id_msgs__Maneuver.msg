# A maneuver annotation written by lolo-id record.
uint8 EVENT_START=0
uint8 EVENT_END=1
uint8 EVENT_GUARD=2
std_msgs/Header header
uint8 event
string kind
uint32 index
string name
string settings
string detail
