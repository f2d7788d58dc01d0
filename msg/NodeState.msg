# The state of one task-tree node on one robot: id, label and kind, then the fields of tree/nodes.py's NodeState.
string id                     # stable node id, the same on every robot ("0", "0.1", "0.1.2", ...)
string label                  # human name: "PickAndPlace(Cup)" for a leaf, "THEN 0.1" for a goal
string kind                   # a goal kind's keyword (THEN, AND, OR, ...) or BEHAVIOUR
float64 activation_level      # priority handed down by the parent (top-down)
float64 activation_potential  # how cheap this node is for this robot (bottom-up)
bool active                   # this robot is working on it (leaf) / inside it (goal)
bool done                     # this robot finished it (leaf) / it is complete (goal)
bool peer_active              # this node is active on this robot or on any peer
bool peer_done                # this node is done on this robot or on any peer
string owner                  # robot that holds or held the leaf; empty when none
