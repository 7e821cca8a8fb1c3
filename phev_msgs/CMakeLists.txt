cmake_minimum_required(VERSION 3.8)
project(phev_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PlantState.msg"
  "msg/PowertrainCommand.msg"
  "msg/DischargePlan.msg"
  "msg/TripInfo.msg"
  "srv/ComputePlan.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

# the wheels' imported targets name a Python include directory that does not exist here
include(cmake/drop_missing_wheel_includes.cmake)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
