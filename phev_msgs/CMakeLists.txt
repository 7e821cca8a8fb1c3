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

# The ROS 2 interface wheels from PyPI were built in a manylinux container and export
# that machine's Python include directory (/opt/python/cpXY-cpXY/include/pythonX.Y)
# in their imported targets; CMake refuses to generate with a non-existent include
# path. Drop such paths (only those under /opt/python that do not exist here), so the
# same file builds against the wheels and against a normal /opt/ros/jazzy install.
get_property(_phev_imported_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _phev_imported_targets)
  get_target_property(_includes ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _includes)
    continue()
  endif()
  set(_kept "")
  foreach(_dir IN LISTS _includes)
    if(_dir MATCHES "^/opt/python/" AND NOT EXISTS "${_dir}")
      continue()
    endif()
    list(APPEND _kept "${_dir}")
  endforeach()
  set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
