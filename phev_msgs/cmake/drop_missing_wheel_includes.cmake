# The ROS 2 interface wheels from PyPI were built in a manylinux container and export
# that machine's Python include directory (/opt/python/cpXY-cpXY/include/pythonX.Y)
# in their imported targets; CMake refuses to generate with a non-existent include
# path. This file drops such paths (only those under /opt/python that do not exist
# here) from every imported target of the top directory, at the end of its
# configuration, so that a package builds against the wheels and against a normal
# /opt/ros/jazzy install alike. phev_msgs includes it; tools/launch_check.sh hands it to
# another package's build as CMAKE_PROJECT_INCLUDE.

function(_phev_drop_missing_wheel_includes)
  get_property(_imported DIRECTORY "${CMAKE_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _imported)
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
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL _phev_drop_missing_wheel_includes)
