<!-- gmmx_node (docs/ros.md): GMM mapping of a PointCloud2 topic with poses from tf, and with
     planner:=true the onboard planner's chosen motion primitive on ~path. Parameters are named like
     octomap_server's where one exists.
     roslaunch gmmx gmmx_node.launch cloud_in:=/os_cloud_node/points frame_id:=map
-->
<launch>
  <arg name="cloud_in" default="cloud_in"/>
  <arg name="frame_id" default="map"/>
  <arg name="max_range" default="5.0"/>
  <arg name="resolution" default="0.2"/>
  <arg name="windows" default="10"/>
  <arg name="components" default="10"/>
  <arg name="backend" default="auto"/>
  <arg name="threads" default="0"/>
  <arg name="save_path" default=""/>
  <arg name="queue_size" default="10"/>
  <arg name="publish_grid" default="true"/>
  <arg name="planner" default="false"/>
  <arg name="plan_period" default="1.0"/>
  <!-- The planner's exploration bounds (world frame, m): required with planner:=true. -->
  <arg name="bounds_min_x" default="0"/>
  <arg name="bounds_min_y" default="0"/>
  <arg name="bounds_min_z" default="0"/>
  <arg name="bounds_max_x" default="0"/>
  <arg name="bounds_max_y" default="0"/>
  <arg name="bounds_max_z" default="0"/>
  <arg name="output" default="screen"/>

  <node pkg="gmmx" type="gmmx_node" name="gmmx_node" output="$(arg output)">
    <remap from="cloud_in" to="$(arg cloud_in)"/>
    <param name="frame_id" value="$(arg frame_id)"/>
    <param name="sensor_model/max_range" value="$(arg max_range)"/>
    <param name="resolution" value="$(arg resolution)"/>
    <param name="windows" value="$(arg windows)"/>
    <param name="components" value="$(arg components)"/>
    <param name="keyframe_box/x" value="2.0"/>
    <param name="keyframe_box/y" value="2.0"/>
    <param name="keyframe_box/z" value="1.0"/>
    <param name="backend" value="$(arg backend)"/>
    <param name="threads" value="$(arg threads)"/>
    <param name="save_path" value="$(arg save_path)"/>
    <param name="queue_size" value="$(arg queue_size)"/>
    <param name="publish_grid" value="$(arg publish_grid)"/>
    <param name="planner/enabled" value="$(arg planner)"/>
    <param name="planner/period" value="$(arg plan_period)"/>
    <param name="bounds/min_x" value="$(arg bounds_min_x)"/>
    <param name="bounds/min_y" value="$(arg bounds_min_y)"/>
    <param name="bounds/min_z" value="$(arg bounds_min_z)"/>
    <param name="bounds/max_x" value="$(arg bounds_max_x)"/>
    <param name="bounds/max_y" value="$(arg bounds_max_y)"/>
    <param name="bounds/max_z" value="$(arg bounds_max_z)"/>
  </node>
</launch>
