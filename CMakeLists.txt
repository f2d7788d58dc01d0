cmake_minimum_required(VERSION 3.0.2)
project(multi_robot_task_tree)

find_package(catkin REQUIRED COMPONENTS
  message_generation
  std_msgs
  geometry_msgs
  sensor_msgs
  actionlib_msgs
)

# The Python package lives in src/multi_robot_task_tree (see setup.py).
catkin_python_setup()

add_message_files(FILES
  NodeState.msg
  TreeState.msg
  Detection.msg
  ObjectPoses.msg
  ObjectHolders.msg
  TaskEvent.msg
)
add_service_files(FILES
  GetObjectPose.srv
  ListObjects.srv
)
add_action_files(FILES
  PickAndPlace.action
)
generate_messages(DEPENDENCIES std_msgs geometry_msgs sensor_msgs actionlib_msgs)

catkin_package(CATKIN_DEPENDS message_runtime std_msgs geometry_msgs sensor_msgs actionlib_msgs)

# Plain install(PROGRAMS): catkin_install_python would pin the shebang to the interpreter catkin ran
# with (Debian's python3, which cannot see the venv); `#!/usr/bin/env python3` picks the active venv.
file(GLOB MRTT_SCRIPTS ${PROJECT_SOURCE_DIR}/scripts/*)
install(PROGRAMS ${MRTT_SCRIPTS} DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
install(DIRECTORY launch urdf config DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
