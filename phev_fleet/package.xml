<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>phev_fleet</name>
  <version>0.1.0</version>
  <description>Fleet scale on Ray: synthetic commuters, plans for every commuter, strategy evaluation and report.</description>
  <maintainer email="maintainers@phev-energy.org">PHEV energy-management maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>phev_core</exec_depend>
  <exec_depend>phev_planner</exec_depend>
  <exec_depend>phev_ecms</exec_depend>
  <exec_depend>phev_plant_sim</exec_depend>
  <exec_depend>phev_comparison</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- no rosdep key (ros/rosdistro rosdep/python.yaml, 2026-12-17): ray pyarrow; pip install -r requirements.txt -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
