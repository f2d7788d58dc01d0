<launch>
  <!-- One robot of the team, in its namespace /<robot>: its URDF as robot_description (under a massless
       root, base_footprint), Debian's robot_state_publisher (TF frames <robot>/<link> from the joint
       states the sim publishes) and its task-tree node. team.launch starts this file once per robot of
       the scenario (through the robot_launcher node); a robot's own machine can launch it alone. With
       vision_node:=true it also starts the vision node (/vision) on this robot's head camera. Every
       node is required. -->
  <arg name="robot" doc="the robot's name, as in the scenario; its namespace"/>
  <arg name="urdf" default="stand_in" doc="the robot's URDF; stand_in: its stand-in's (urdf/pr2.urdf for pr2, pr2_2, ...)"/>
  <arg name="description" default="true" doc="set /ROBOT/robot_description from urdf (false: it is set already; the robot launcher sets every robot's at once, saving a rosrun per robot)"/>
  <arg name="task" doc="task file (YAML), an absolute path"/>
  <arg name="scenario" doc="scenario file (YAML), an absolute path"/>
  <arg name="team_file" default="none" doc="team file from make_team_keys; none: run_keys or plain"/>
  <arg name="run_keys" default="none" doc="the node that makes the run's keys (/run_keys), whose team file the robot waits for; none: no such node"/>
  <arg name="plain" default="false" doc="plain ZeroMQ links without authentication, to the endpoints of team"/>
  <arg name="team" default="none" doc="with plain links and no team file: every robot's endpoint, name@host:port,..."/>
  <arg name="loop_hz" default="20.0" doc="task-tree update loop, cycles per simulated second"/>
  <arg name="allocation" default="lookahead" doc="which free step the robot claims: lookahead or paper"/>
  <arg name="object_source" default="ground_truth" doc="where object poses come from: ground_truth (the sim) or vision (the vision service)"/>
  <arg name="min_subscribers" default="1" doc="start work once this many nodes listen to the robot's state and events (the run monitor, the recorder)"/>
  <arg name="vision_node" default="false" doc="start the vision node (/vision) on this robot's head camera"/>
  <arg name="self_filter" default="all" doc="with vision_node:=true: the robots whose bodies the vision node keeps out of its regions, comma-separated; all: every robot with a robot_description"/>

  <group ns="$(arg robot)">
    <param if="$(eval arg('description') and arg('urdf') == 'stand_in')" name="robot_description"
           command="rosrun multi_robot_task_tree robot_description --robot $(arg robot)"/>
    <param if="$(eval arg('description') and arg('urdf') != 'stand_in')" name="robot_description"
           command="rosrun multi_robot_task_tree robot_description $(arg urdf)"/>
    <node name="task_tree" pkg="multi_robot_task_tree" type="robot_node" output="screen" required="true">
      <param name="object_source" value="$(arg object_source)"/>
      <param name="task" value="$(arg task)"/>
      <param name="scenario" value="$(arg scenario)"/>
      <param unless="$(eval arg('team_file') == 'none')" name="team_file" value="$(arg team_file)"/>
      <param unless="$(eval arg('run_keys') == 'none')" name="run_keys" value="$(arg run_keys)"/>
      <param name="plain" value="$(arg plain)"/>
      <param unless="$(eval arg('team') == 'none')" name="team" value="$(arg team)"/>
      <param name="loop_hz" value="$(arg loop_hz)"/>
      <param name="allocation" value="$(arg allocation)"/>
      <param name="min_subscribers" value="$(arg min_subscribers)"/>
    </node>
    <node name="robot_state_publisher" pkg="robot_state_publisher" type="robot_state_publisher" required="true">
      <param name="tf_prefix" value="$(arg robot)"/>
    </node>
  </group>

  <!-- The vision node: this robot's head camera topics and TF in, /vision/* out. -->
  <node if="$(arg vision_node)" name="vision" pkg="multi_robot_task_tree" type="vision_node" output="screen"
        required="true">
    <param name="camera" value="/$(arg robot)/head_camera"/>
    <param unless="$(eval arg('self_filter') == 'all')" name="robots" value="$(arg self_filter)"/>
  </node>
</launch>
