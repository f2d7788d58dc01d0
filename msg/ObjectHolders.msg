# Which robot's gripper holds each held object (the sim's grasps); an object not listed is in no gripper.
# And which robot's arm is at work on each object (a pick-and-place of it under way, from the approach to
# the end of the retreat): a wider list than the first, for the robots' world checks.
std_msgs/Header header
string[] objects
string[] robots
string[] picked_objects
string[] picking_robots
