cmake_minimum_required(VERSION 3.16)
project(foosball_interfaces C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/BallState.msg"
  "msg/RodTargets.msg"
  "msg/GameState.msg"
  "msg/TableState.msg"
  "msg/TableView.msg"
  "srv/ResetGame.srv"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
