<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>phev_core</name>
  <version>0.1.0</version>
  <description>Plain-Python core of the PHEV discharge-strategy stack: trips and trip bags, scenarios, bag type support (later: vehicle parameters and maps, the quasi-static powertrain model). No rclpy.</description>
  <maintainer email="maintainers@phev-energy.org">PHEV energy-management maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>phev_msgs</depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- no rosdep key (ros/rosdistro rosdep/python.yaml, 2026-12-17): mcap; pip install -r requirements.txt
       (the key mcap-ros2-support is another package, which depends on mcap) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
