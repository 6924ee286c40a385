cmake_minimum_required(VERSION 3.8)
project(packing_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ObjectViews.msg"
  "msg/ObjectCatalog.msg"
  "msg/Placement.msg"
  "msg/PlacementArray.msg"
  "msg/PackingMetrics.msg"
  "msg/SkippedObject.msg"
  "msg/PlacementExecution.msg"
  "srv/SelectObject.srv"
  "srv/PlanPlacement.srv"
  "srv/PlanPacking.srv"
  "srv/ResetScene.srv"
  "srv/ApplyPlacement.srv"
  "srv/ReleaseScene.srv"
  "action/Pack.action"
  "action/ExecutePlan.action"
  DEPENDENCIES std_msgs geometry_msgs sensor_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
