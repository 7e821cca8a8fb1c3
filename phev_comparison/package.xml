<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>phev_comparison</name>
  <version>0.1.0</version>
  <description>The strategy comparison: strategy table, ROS and library engines composing planner, ECMS and plant, yardsticks, calibration, recorder and report, and their parameter files.</description>
  <maintainer email="maintainers@phev-energy.org">PHEV energy-management maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>phev_msgs</exec_depend>
  <exec_depend>phev_core</exec_depend>
  <exec_depend>phev_planner</exec_depend>
  <exec_depend>phev_ecms</exec_depend>
  <exec_depend>phev_plant_sim</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- the mcap Python writer has no rosdep key: pip install mcap (README.md, "With a ROS 2 Jazzy installation") -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
