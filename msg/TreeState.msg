# The whole tree's state on one robot, published once per update cycle.
std_msgs/Header header
string robot
uint64 cycle
bool busy                     # the robot's work mutex is held
string running                # id of the leaf being executed, empty when idle
float64 threshold             # the activation threshold it runs with: a leaf over it may be taken
NodeState[] nodes             # in pre-order, root first
