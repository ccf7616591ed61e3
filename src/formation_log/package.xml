<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>formation_log</name>
  <version>0.1.0</version>
  <description>Rosbag2-layout MCAP writing, recording and reading for formation runs, without rosbag2.</description>
  <maintainer email="dev@formation-robotics.org">formation developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>formation_ros</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>formation_core</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
