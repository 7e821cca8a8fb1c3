<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>phev_tests</name>
  <version>0.1.0</version>
  <description>The workspace's test suite (end to end across the packages and their executables), as a
    test-only package so that `colcon test` runs it and `colcon test-result` reports it.</description>
  <maintainer email="maintainers@phev-energy.org">PHEV energy-management maintainers</maintainer>
  <license>Apache-2.0</license>

  <test_depend>phev_msgs</test_depend>
  <test_depend>phev_core</test_depend>
  <test_depend>phev_planner</test_depend>
  <test_depend>phev_ecms</test_depend>
  <test_depend>phev_plant_sim</test_depend>
  <test_depend>phev_comparison</test_depend>
  <test_depend>phev_bringup</test_depend>
  <test_depend>phev_fleet</test_depend>
  <test_depend>ament_index_python</test_depend>
  <test_depend>rclpy</test_depend>
  <!-- the launch file test, skipped where launch and launch_ros are not installed -->
  <test_depend>launch</test_depend>
  <test_depend>launch_ros</test_depend>
  <test_depend>python3-numpy</test_depend>
  <test_depend>python3-yaml</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- no rosdep key (ros/rosdistro rosdep/python.yaml, 2026-12-17): mcap mcap_ros2; pip install -r requirements.txt -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
