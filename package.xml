<?xml version="1.0"?>
<package format="2">
  <name>multi_robot_task_tree</name>
  <version>0.1.0</version>
  <description>
    Decentralised multi-robot task allocation over a shared hierarchical task tree
    (THEN / AND / OR goals, behaviour leaves): activation spreads down, potential flows up,
    and peers on different robots coordinate over ZeroMQ so no step is done twice.
  </description>
  <maintainer email="maintainers@multi-robot-task-tree.example.org">multi_robot_task_tree maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>actionlib_msgs</depend>
  <exec_depend>message_runtime</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>roslib</exec_depend>
  <exec_depend>rosgraph</exec_depend>
  <exec_depend>actionlib</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <exec_depend>rosbash</exec_depend>

  <!-- Python libraries, by rosdep key. Debian has no pybullet and no rosbags: their keys install
       from PyPI (the project's own set-up pins every version in requirements.txt). -->
  <exec_depend>python3-rospkg</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-zmq</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>
  <exec_depend>python3-joblib</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-pybullet-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>rostest</test_depend>
  <test_depend>rostopic</test_depend>
  <test_depend>rosnode</test_depend>
  <test_depend>rosservice</test_depend>
  <test_depend>rosparam</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-hypothesis</test_depend>
</package>
