# around_4: four robots, one on each side of the table, each keeping to its own quarter (a pinwheel:
# every robot works on its right-hand side, so no two arms reach into one space). Frame: table centre
# at the origin, 0.9 m along x, 1.2 m along y; pr2 at -x facing +x, baxter at +x facing -x, pr2_2
# beside the table at -y facing +y, baxter_2 at +y facing -y (sim/robots.py base_yaw). Until the
# team's arms keep clear of each other by themselves, can_do holds each robot to its quarter.
#
#                      baxter_2 (0, 0.9): Lettuce
#        (-x, +y) Lettuce (-0.12, 0.48)     (+x, +y) Left_Bread (0.40, 0.28), Tea (0.38, 0.08)
#   pr2 (-0.75, 0)                                                        baxter (0.75, 0)
#        (-x, -y) Cup (-0.38, -0.10),       (+x, -y) Sugar (0.12, -0.48), Meat (0.00, -0.45)
#                 Right_Bread (-0.40, -0.28)
#                      pr2_2 (0, -0.9): Sugar, Meat
name: around_4
description: Four robots around the table, one per side, each on its own quarter of the tea-time objects.
robots:
  pr2:      {base: [-0.75, 0.0, 0.0], gripper_start: [-0.45, -0.15, 0.85], can_do: [Cup, Right_Bread]}
  pr2_2:    {base: [0.0, -0.9, 0.0],  gripper_start: [0.15, -0.6, 0.85],   can_do: [Sugar, Meat]}
  baxter:   {base: [0.75, 0.0, 0.0],  gripper_start: [0.45, 0.15, 0.85],   can_do: [Tea, Left_Bread]}
  baxter_2: {base: [0.0, 0.9, 0.0],   gripper_start: [-0.15, 0.6, 0.85],   can_do: [Lettuce]}
objects:
  Cup:         {position: [-0.38, -0.10, 0.65], place: [-0.28, 0.0, 0.65]}
  Right_Bread: {position: [-0.40, -0.28, 0.65], place: [-0.29, -0.18, 0.65]}
  Sugar:       {position: [0.12, -0.48, 0.65],  place: [0.25, -0.45, 0.65]}
  Meat:        {position: [0.0, -0.45, 0.65],   place: [0.10, -0.36, 0.65]}
  Tea:         {position: [0.38, 0.08, 0.65],   place: [0.28, -0.01, 0.65]}
  Left_Bread:  {position: [0.40, 0.28, 0.65],   place: [0.29, 0.18, 0.65]}
  Lettuce:     {position: [-0.12, 0.48, 0.65],  place: [-0.25, 0.45, 0.65]}
