cmake_minimum_required(VERSION 3.8)
project(formation_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/CentroidInput.msg"
  "msg/ConsensusState.msg"
  "msg/Event.msg"
  "msg/FormationChange.msg"
  "msg/SharedState.msg"
  "msg/GainsChange.msg"
  "msg/VehicleStates.msg"
  "srv/SetFormation.srv"
  "srv/SetGains.srv"
  "srv/SetReference.srv"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
