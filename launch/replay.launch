<launch>
  <!-- A recorded run again, in rviz: rosbag play of the bag (its /clock, every robot's joint states, TF
       with the links' frames, the objects, the markers' inputs) and every robot's robot_description
       from the scenario, so rviz shows the arms move as they moved. Nothing of the run is started: no
       sim, no robot node. The launch stays up when the bag ends (Ctrl-C ends it). -->
  <arg name="bag" default="runs/run.bag"
       doc="the bag to play (recorded by team.launch record:=true, the default is its bag, or by run_experiment --sim pybullet); a relative path is taken from the directory roslaunch runs in"/>
  <arg name="scenario" default="$(find multi_robot_task_tree)/config/scenarios/tea_time_1.yaml"
       doc="the scenario the bag was recorded on (its team, objects and places)"/>
  <arg name="rate" default="1.0" doc="playback speed: simulated seconds of the bag per wall second"/>
  <arg name="rviz" default="true" doc="open rviz (needs a display) configured for the scenario's team"/>
  <arg name="markers" default="true" doc="publish /task_markers from the bag's tree states and events"/>

  <arg name="here" value="$(optenv PWD .)"/>
  <arg name="bag_path" value="$(eval arg('bag') if arg('bag').startswith('/') else arg('here') + '/' + arg('bag'))"/>
  <arg name="scenario_path" value="$(eval arg('scenario') if arg('scenario').startswith('/') else arg('here') + '/' + arg('scenario'))"/>

  <param name="use_sim_time" value="true"/>
  <node name="robot_launcher" pkg="multi_robot_task_tree" type="robot_launcher" required="true">
    <param name="scenario" value="$(arg scenario_path)"/>
    <param name="replay" value="true"/>
  </node>
  <!-- The bag's own /clock drives the replay's time. -->
  <node name="player" pkg="rosbag" type="play" args="$(arg bag_path) -r $(arg rate)"/>
  <node if="$(arg markers)" name="task_markers" pkg="multi_robot_task_tree" type="task_markers">
    <param name="scenario" value="$(arg scenario_path)"/>
  </node>
  <node if="$(arg rviz)" name="rviz" pkg="multi_robot_task_tree" type="team_rviz" args="$(arg scenario_path)"/>
</launch>
