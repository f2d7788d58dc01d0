<launch>
  <!-- The team of the scenario shares one task: the pybullet sim (every robot of the scenario, an action
       server per robot), the robot launcher (launch/robot.launch once per robot: its namespace,
       robot_description, robot_state_publisher and task-tree node; peers over CURVE-authenticated
       ZeroMQ), optionally the vision node, the markers, rviz and the recorder; the run monitor ends the
       launch when the task is done. Every node takes the team from the scenario file. Every node is
       required: one that exits ends the launch at once. Also by its old name, two_robot_demo.launch.
       roslaunch with the option ros-args lists the arguments and what each does. -->
  <arg name="task" default="$(find multi_robot_task_tree)/config/tasks/tea_time.yaml"
       doc="task file (YAML); a relative path is taken from the directory roslaunch runs in"/>
  <arg name="scenario" default="$(find multi_robot_task_tree)/config/scenarios/tea_time_1.yaml"
       doc="scenario file (YAML): the team (any number of robots: pr2, baxter, pr2_2, baxter_b, ...), objects, places"/>
  <arg name="gui" default="false" doc="open the pybullet window (needs a display)"/>
  <arg name="record" default="false" doc="record the run to a bag (see bag): every robot's state, events, joint states, gripper pose, TF"/>
  <arg name="bag" default="runs/run.bag" doc="with record:=true, the bag file to write"/>
  <arg name="record_images" default="false"
       doc="with record:=true, also the head camera (rgb, depth, camera_info) the vision node reads and its annotated image: analyze_bag --frames draws from them (about 2 MB a frame)"/>
  <arg name="real_time_factor" default="1.0"
       doc="simulated seconds per wall second; 0: as fast as the machine goes"/>
  <arg name="loop_hz" default="20.0" doc="task-tree update loop, cycles per simulated second"/>
  <arg name="allocation" default="lookahead"
       doc="which free step a robot claims: lookahead (every robot plans the team's remaining work and claims its own part) or paper (the published nearest-first rule)"/>
  <arg name="team_file" default="none"
       doc="team file from make_team_keys (endpoints, CURVE keys); none: keys are made for this run in a private temporary directory, removed when the launch ends"/>
  <arg name="plain" default="false" doc="plain ZeroMQ links without authentication, on host and ports"/>
  <arg name="host" default="127.0.0.1" doc="address the robots listen on and reach each other at (without team_file)"/>
  <arg name="ports" default="5601"
       doc="the robots' ZeroMQ ports (without team_file): one per robot in the scenario's order, comma-separated, or the first only (each next robot one up)"/>
  <arg name="vision" default="false"
       doc="the first robot with a head camera (the PR2) finds objects through the vision service, which the vision node serves from that camera"/>
  <arg name="baxter_vision" default="false" doc="with vision:=true, every other robot of the team (the Baxter, in the tea-time demo) uses the vision service too"/>
  <arg name="vision_rate" default="2" doc="head-camera frames per second (at most, of the wall and the simulated clock), rendered while someone subscribes"/>
  <arg name="rviz" default="false"
       doc="open rviz (needs a display) configured for the scenario's team (team_rviz, from config/rviz/team.rviz): every robot, TF, table, objects in their steps' states, places, the cameras' views"/>
  <arg name="markers" default="false" doc="publish /task_markers (on with rviz:=true): each object coloured by its step's state, with the robot's name"/>
  <arg name="json" default="none" doc="write the run's JSON to this file; none: do not write it"/>
  <arg name="timeout" default="300.0" doc="wall seconds after which the run monitor stops an unfinished run"/>

  <!-- Paths as the user typed them, relative to the directory roslaunch runs in (nodes run in ROS_HOME). -->
  <arg name="here" value="$(optenv PWD .)"/>
  <arg name="task_path" value="$(eval arg('task') if arg('task').startswith('/') else arg('here') + '/' + arg('task'))"/>
  <arg name="scenario_path" value="$(eval arg('scenario') if arg('scenario').startswith('/') else arg('here') + '/' + arg('scenario'))"/>
  <arg name="bag_path" value="$(eval arg('bag') if arg('bag').startswith('/') else arg('here') + '/' + arg('bag'))"/>
  <arg name="json_path" value="$(eval arg('json') if arg('json') == 'none' or arg('json').startswith('/') else arg('here') + '/' + arg('json'))"/>
  <arg name="team_path" value="$(eval arg('team_file') if arg('team_file') == 'none' or arg('team_file').startswith('/') else arg('here') + '/' + arg('team_file'))"/>
  <arg name="run_keys" value="$(eval arg('team_file') == 'none' and not arg('plain'))"/>

  <param name="use_sim_time" value="true"/>

  <!-- launch/robot.launch for each robot of the scenario (and the vision node on the camera's robot); first,
       since its robots are the slowest to come up (roslaunch starts nodes one after the other). -->
  <node name="robot_launcher" pkg="multi_robot_task_tree" type="robot_launcher" output="screen" required="true">
    <param name="task" value="$(arg task_path)"/>
    <param name="scenario" value="$(arg scenario_path)"/>
    <param unless="$(eval arg('team_file') == 'none')" name="team_file" value="$(arg team_path)"/>
    <param if="$(arg run_keys)" name="run_keys" value="/run_keys"/>
    <param name="plain" value="$(arg plain)"/>
    <param name="host" value="$(arg host)"/>
    <param name="ports" type="str" value="$(arg ports)"/>
    <param name="loop_hz" value="$(arg loop_hz)"/>
    <param name="allocation" value="$(arg allocation)"/>
    <param name="vision" value="$(arg vision)"/>
    <param name="vision_all" value="$(arg baxter_vision)"/>
    <param name="min_subscribers" value="$(eval 2 if arg('record') else 1)"/>
  </node>

  <node if="$(arg run_keys)" name="run_keys" pkg="multi_robot_task_tree" type="run_keys" output="screen"
        required="true">
    <param name="scenario" value="$(arg scenario_path)"/>
    <param name="host" value="$(arg host)"/>
    <param name="ports" type="str" value="$(arg ports)"/>
  </node>

  <node name="sim" pkg="multi_robot_task_tree" type="sim_node" output="screen" required="true">
    <param name="scenario" value="$(arg scenario_path)"/>
    <param name="task" value="$(arg task_path)"/>
    <param name="gui" value="$(arg gui)"/>
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
    <param name="vision_rate" value="$(arg vision_rate)"/>
  </node>

  <node if="$(eval arg('markers') or arg('rviz'))" name="task_markers" pkg="multi_robot_task_tree"
        type="task_markers">
    <param name="scenario" value="$(arg scenario_path)"/>
  </node>
  <!-- Not required: closing the window leaves the run going. -->
  <node if="$(arg rviz)" name="rviz" pkg="multi_robot_task_tree" type="team_rviz" args="$(arg scenario_path)"/>

  <node name="run_monitor" pkg="multi_robot_task_tree" type="run_monitor" output="screen" required="true">
    <param name="task" value="$(arg task_path)"/>
    <param name="scenario" value="$(arg scenario_path)"/>
    <param unless="$(eval arg('json') == 'none')" name="json" value="$(arg json_path)"/>
    <param name="timeout" value="$(arg timeout)"/>
  </node>

  <!-- rosbag record of the team's topics (ros/team.py), started once /clock ticks. -->
  <node if="$(arg record)" name="recorder" pkg="multi_robot_task_tree" type="recorder" required="true"
        args="$(arg scenario_path) $(arg bag_path) --images $(arg record_images)"/>
</launch>
