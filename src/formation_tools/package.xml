<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>formation_tools</name>
  <version>0.1.0</version>
  <description>The formation command (check, simulate, fly, analyze, graph, ...) and a ros2 CLI subset.</description>
  <maintainer email="dev@formation-robotics.org">formation developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>formation_core</exec_depend>
  <exec_depend>formation_ros</exec_depend>
  <exec_depend>formation_log</exec_depend>
  <exec_depend>formation_sim</exec_depend>
  <exec_depend>formation_agent</exec_depend>
  <exec_depend>formation_leader</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>formation_interfaces</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
