<?xml version="1.0"?>
<!-- Installed beside the launch file (share/gmmx) so that rospack finds the gmmx package and
     roslaunch finds gmmx_node in it (ROS_PACKAGE_PATH must include the install's share folder). -->
<package format="2">
  <name>gmmx</name>
  <version>0.1.0</version>
  <description>Communication-efficient 3D exploration with Gaussian mixture model maps: gmmx_node</description>
  <maintainer email="gmmx@localhost">gmmx</maintainer>
  <license>unspecified</license>
</package>
