<launch>
  <!-- Two simulated robots share one task: the pybullet sim, one task-tree node per robot (peers over
       ZeroMQ), optionally the recorder; the run monitor ends the launch when the task is done. -->
  <arg name="task" default="$(find multi_robot_task_tree)/config/tasks/tea_time.yaml"/>
  <arg name="scenario" default="$(find multi_robot_task_tree)/config/scenarios/tea_time_1.yaml"/>
  <arg name="gui" default="false"/>
  <arg name="record" default="false"/>
  <arg name="rate" default="1.0" doc="simulated seconds per wall second"/>
  <arg name="loop_rate" default="20" doc="task-tree update loop, Hz"/>
  <arg name="team_file" default="" doc="team file from make_team_keys: endpoints and CURVE keys"/>
  <arg name="plain" default="false" doc="plain ZeroMQ links without authentication (then host/ports below)"/>
  <arg name="host" default="127.0.0.1"/>
  <arg name="pr2_port" default="5601"/>
  <arg name="baxter_port" default="5602"/>
  <arg name="vision" default="false" doc="the PR2 finds objects with the head camera (vision service)"/>
  <arg name="baxter_vision" default="false" doc="the Baxter uses the vision service too"/>
  <arg name="vision_rate" default="2" doc="camera looks per wall second"/>
  <arg name="json" default="" doc="write the run's JSON here"/>
  <arg name="timeout" default="300"/>
  <arg name="bag" default="$(env PWD)/runs/run.bag"/>

  <param name="use_sim_time" value="true"/>
  <arg name="team" value="pr2@$(arg host):$(arg pr2_port),baxter@$(arg host):$(arg baxter_port)"/>

  <node name="sim" pkg="multi_robot_task_tree" type="sim_node" output="screen" required="true">
    <param name="scenario" value="$(arg scenario)"/>
    <param name="task" value="$(arg task)"/>
    <param name="gui" value="$(arg gui)"/>
    <param name="rate" value="$(arg rate)"/>
    <param name="vision" value="$(arg vision)"/>
    <param name="vision_rate" value="$(arg vision_rate)"/>
  </node>

  <group ns="pr2">
    <node name="task_tree" pkg="multi_robot_task_tree" type="robot_node" output="screen">
      <param if="$(arg vision)" name="object_source" value="vision"/>
      <param name="task" value="$(arg task)"/>
      <param name="scenario" value="$(arg scenario)"/>
      <param name="team_file" value="$(arg team_file)"/>
      <param name="plain" value="$(arg plain)"/>
      <param name="team" value="$(arg team)"/>
      <param name="loop_hz" value="$(arg loop_rate)"/>
      <param name="min_subscribers" value="$(eval 2 if arg('record') else 1)"/>
    </node>
  </group>
  <group ns="baxter">
    <node name="task_tree" pkg="multi_robot_task_tree" type="robot_node" output="screen">
      <param if="$(arg baxter_vision)" name="object_source" value="vision"/>
      <param name="task" value="$(arg task)"/>
      <param name="scenario" value="$(arg scenario)"/>
      <param name="team_file" value="$(arg team_file)"/>
      <param name="plain" value="$(arg plain)"/>
      <param name="team" value="$(arg team)"/>
      <param name="loop_hz" value="$(arg loop_rate)"/>
      <param name="min_subscribers" value="$(eval 2 if arg('record') else 1)"/>
    </node>
  </group>

  <node name="run_monitor" pkg="multi_robot_task_tree" type="run_monitor" output="screen" required="true">
    <param name="robots" value="pr2,baxter"/>
    <param name="task" value="$(arg task)"/>
    <param name="scenario" value="$(arg scenario)"/>
    <param name="json" value="$(arg json)"/>
    <param name="timeout" value="$(arg timeout)"/>
  </node>

  <node if="$(arg record)" name="recorder" pkg="rosbag" type="record"
        args="-O $(arg bag) /clock /pr2/task_tree/state /baxter/task_tree/state /pr2/gripper_pose /baxter/gripper_pose /sim/object_poses /vision/object_poses /pr2/pick_and_place/status /baxter/pick_and_place/status /pr2/pick_and_place/feedback /baxter/pick_and_place/feedback"/>
</launch>
