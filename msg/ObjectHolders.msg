# Which robot's gripper holds each held object (the sim's grasps); an object not listed is in no gripper.
std_msgs/Header header
string[] objects
string[] robots
