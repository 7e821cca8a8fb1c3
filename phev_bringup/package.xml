<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>phev_bringup</name>
  <version>0.1.0</version>
  <description>Launch file and Foxglove layout of the PHEV stack, and the comparison commands of phev_comparison under this package's name.</description>
  <maintainer email="maintainers@phev-energy.org">PHEV energy-management maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>phev_core</exec_depend>
  <exec_depend>phev_ecms</exec_depend>
  <exec_depend>phev_planner</exec_depend>
  <exec_depend>phev_plant_sim</exec_depend>
  <exec_depend>phev_comparison</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
