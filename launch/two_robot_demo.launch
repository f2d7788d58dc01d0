<launch>
  <!-- Two simulated robots share one task: the pybullet sim, one task-tree node per robot (peers over
       CURVE-authenticated ZeroMQ), optionally the recorder; the run monitor ends the launch when the
       task is done. Every node is required: one that exits ends the launch at once.
       roslaunch with the option ros-args lists the arguments and what each does. -->
  <arg name="task" default="$(find multi_robot_task_tree)/config/tasks/tea_time.yaml"
       doc="task file (YAML); a relative path is taken from the directory roslaunch runs in"/>
  <arg name="scenario" default="$(find multi_robot_task_tree)/config/scenarios/tea_time_1.yaml"
       doc="scenario file (YAML): robots, objects, places"/>
  <arg name="gui" default="false" doc="open the pybullet window (needs a display)"/>
  <arg name="record" default="false" doc="record the run to a bag (see bag)"/>
  <arg name="bag" default="runs/run.bag" doc="with record:=true, the bag file to write"/>
  <arg name="record_images" default="false"
       doc="with record:=true, also the head camera (rgb, depth, camera_info), TF and the vision node's annotated image: analyze_bag --frames draws from them (about 2 MB a frame)"/>
  <arg name="real_time_factor" default="1.0"
       doc="simulated seconds per wall second; 0: as fast as the machine goes"/>
  <arg name="loop_hz" default="20" doc="task-tree update loop, cycles per simulated second"/>
  <arg name="allocation" default="lookahead"
       doc="which free step a robot claims: lookahead (every robot plans the team's remaining work and claims its own part) or paper (the published nearest-first rule)"/>
  <arg name="team_file" default="none"
       doc="team file from make_team_keys (endpoints, CURVE keys); none: keys are made for this run in a private temporary directory, removed when the launch ends"/>
  <arg name="plain" default="false" doc="plain ZeroMQ links without authentication, on host and the ports below"/>
  <arg name="host" default="127.0.0.1" doc="address the robots listen on and reach each other at (without team_file)"/>
  <arg name="pr2_port" default="5601" doc="the PR2's ZeroMQ port (without team_file)"/>
  <arg name="baxter_port" default="5602" doc="the Baxter's ZeroMQ port (without team_file)"/>
  <arg name="vision" default="false" doc="the PR2 finds objects with the head camera (vision service)"/>
  <arg name="baxter_vision" default="false" doc="the Baxter uses the vision service too"/>
  <arg name="vision_rate" default="2" doc="head-camera frames per second (at most, of the wall and the simulated clock), rendered while someone subscribes"/>
  <arg name="rviz" default="false"
       doc="open rviz (needs a display) with config/rviz/two_robot_demo.rviz: robots, TF, table, objects in their steps' states, places, the camera's view"/>
  <arg name="markers" default="false" doc="publish /task_markers (on with rviz:=true): each object coloured by its step's state, with the robot's name"/>
  <arg name="json" default="none" doc="write the run's JSON to this file; none: do not write it"/>
  <arg name="timeout" default="300" doc="wall seconds after which the run monitor stops an unfinished run"/>

  <!-- Paths as the user typed them, relative to the directory roslaunch runs in (nodes run in ROS_HOME). -->
  <arg name="here" value="$(optenv PWD .)"/>
  <arg name="task_path" value="$(eval arg('task') if arg('task').startswith('/') else arg('here') + '/' + arg('task'))"/>
  <arg name="scenario_path" value="$(eval arg('scenario') if arg('scenario').startswith('/') else arg('here') + '/' + arg('scenario'))"/>
  <arg name="bag_path" value="$(eval arg('bag') if arg('bag').startswith('/') else arg('here') + '/' + arg('bag'))"/>
  <arg name="json_path" value="$(eval arg('json') if arg('json') == 'none' or arg('json').startswith('/') else arg('here') + '/' + arg('json'))"/>
  <arg name="team_path" value="$(eval arg('team_file') if arg('team_file') == 'none' or arg('team_file').startswith('/') else arg('here') + '/' + arg('team_file'))"/>
  <arg name="team" value="pr2@$(arg host):$(arg pr2_port),baxter@$(arg host):$(arg baxter_port)"/>
  <arg name="run_keys" value="$(eval arg('team_file') == 'none' and not arg('plain'))"/>

  <param name="use_sim_time" value="true"/>

  <node if="$(arg run_keys)" name="run_keys" pkg="multi_robot_task_tree" type="run_keys" output="screen"
        required="true">
    <param name="team" value="$(arg team)"/>
  </node>

  <node name="sim" pkg="multi_robot_task_tree" type="sim_node" output="screen" required="true">
    <param name="scenario" value="$(arg scenario_path)"/>
    <param name="task" value="$(arg task_path)"/>
    <param name="gui" value="$(arg gui)"/>
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
    <param name="vision_rate" value="$(arg vision_rate)"/>
  </node>

  <!-- The vision node: the PR2's head camera topics and TF in, /vision/* out. -->
  <node if="$(arg vision)" name="vision" pkg="multi_robot_task_tree" type="vision_node" output="screen"
        required="true">
    <param name="camera" value="/pr2/head_camera"/>
    <param name="robots" value="pr2,baxter"/>
  </node>

  <!-- Each robot's URDF (under a massless root, base_footprint: robot_description) and its TF frames
       (<robot>/<link>), from the joint states the sim publishes. -->
  <group ns="pr2">
    <param name="robot_description"
           command="rosrun multi_robot_task_tree robot_description $(find multi_robot_task_tree)/urdf/pr2.urdf"/>
    <node name="robot_state_publisher" pkg="robot_state_publisher" type="robot_state_publisher" required="true">
      <param name="tf_prefix" value="pr2"/>
    </node>
    <node name="task_tree" pkg="multi_robot_task_tree" type="robot_node" output="screen" required="true">
      <param if="$(arg vision)" name="object_source" value="vision"/>
      <param name="task" value="$(arg task_path)"/>
      <param name="scenario" value="$(arg scenario_path)"/>
      <param unless="$(eval arg('team_file') == 'none')" name="team_file" value="$(arg team_path)"/>
      <param if="$(arg run_keys)" name="run_keys" value="/run_keys"/>
      <param name="plain" value="$(arg plain)"/>
      <param name="team" value="$(arg team)"/>
      <param name="loop_hz" value="$(arg loop_hz)"/>
      <param name="allocation" value="$(arg allocation)"/>
      <param name="min_subscribers" value="$(eval 2 if arg('record') else 1)"/>
    </node>
  </group>
  <group ns="baxter">
    <param name="robot_description"
           command="rosrun multi_robot_task_tree robot_description $(find multi_robot_task_tree)/urdf/baxter.urdf"/>
    <node name="robot_state_publisher" pkg="robot_state_publisher" type="robot_state_publisher" required="true">
      <param name="tf_prefix" value="baxter"/>
    </node>
    <node name="task_tree" pkg="multi_robot_task_tree" type="robot_node" output="screen" required="true">
      <param if="$(arg baxter_vision)" name="object_source" value="vision"/>
      <param name="task" value="$(arg task_path)"/>
      <param name="scenario" value="$(arg scenario_path)"/>
      <param unless="$(eval arg('team_file') == 'none')" name="team_file" value="$(arg team_path)"/>
      <param if="$(arg run_keys)" name="run_keys" value="/run_keys"/>
      <param name="plain" value="$(arg plain)"/>
      <param name="team" value="$(arg team)"/>
      <param name="loop_hz" value="$(arg loop_hz)"/>
      <param name="allocation" value="$(arg allocation)"/>
      <param name="min_subscribers" value="$(eval 2 if arg('record') else 1)"/>
    </node>
  </group>

  <node if="$(eval arg('markers') or arg('rviz'))" name="task_markers" pkg="multi_robot_task_tree"
        type="task_markers">
    <param name="robots" value="pr2,baxter"/>
  </node>
  <!-- Not required: closing the window leaves the run going. -->
  <node if="$(arg rviz)" name="rviz" pkg="rviz" type="rviz"
        args="-d $(find multi_robot_task_tree)/config/rviz/two_robot_demo.rviz"/>

  <node name="run_monitor" pkg="multi_robot_task_tree" type="run_monitor" output="screen" required="true">
    <param name="robots" value="pr2,baxter"/>
    <param name="task" value="$(arg task_path)"/>
    <param name="scenario" value="$(arg scenario_path)"/>
    <param unless="$(eval arg('json') == 'none')" name="json" value="$(arg json_path)"/>
    <param name="timeout" value="$(arg timeout)"/>
  </node>

  <!-- The recorder starts once /clock ticks, so its first message has a simulated time. -->
  <arg name="run_topics" value="/clock /pr2/task_tree/state /baxter/task_tree/state /pr2/task_tree/events /baxter/task_tree/events /pr2/gripper_pose /baxter/gripper_pose /sim/object_poses /sim/object_holders /vision/object_poses /pr2/pick_and_place/status /baxter/pick_and_place/status /pr2/pick_and_place/feedback /baxter/pick_and_place/feedback"/>
  <arg name="camera_topics" value="/pr2/head_camera/rgb/image_raw /pr2/head_camera/depth/image_raw /pr2/head_camera/rgb/camera_info /vision/detections /tf /tf_static"/>
  <node if="$(eval arg('record') and not arg('record_images'))" name="recorder" pkg="multi_robot_task_tree"
        type="after_clock" required="true" args="rosbag record -O $(arg bag_path) $(arg run_topics)"/>
  <node if="$(eval arg('record') and arg('record_images'))" name="recorder" pkg="multi_robot_task_tree"
        type="after_clock" required="true" args="rosbag record -O $(arg bag_path) $(arg run_topics) $(arg camera_topics)"/>
</launch>
