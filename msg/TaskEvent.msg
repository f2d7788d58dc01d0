# One thing a robot did or heard, as its controller recorded it (robot/events.py): a claim it made, a
# grant or deny it gave, a step it started or finished, a teammate's done it accepted or refused, a
# teammate presumed gone. Published on /<robot>/task_tree/events as it happens; recorded in every bag.
std_msgs/Header header  # stamp: the event's time, the team clock (simulated seconds); frame_id empty
string robot            # the robot that records it
string kind             # begin claim grant deny lost start done failed interrupted peer_done
                        # peer_done_refused peer_gone peer_back world_done end
string node             # leaf id ("0.1.2"), "" when not about a leaf
string label            # leaf label ("PickAndPlace(Cup)"), "" when not about a leaf
string peer             # the other robot, "" when none
uint64 claim            # claim id, 0 when none
string reason           # why (a deny, a lost claim, a failure, an end), "" when none
