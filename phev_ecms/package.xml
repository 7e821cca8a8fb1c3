<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>phev_ecms</name>
  <version>0.1.0</version>
  <description>On-line ECMS controller at 100 Hz (Sec. 5.1, Eq. 19) with the SoC-reference, cost-to-go and CDCS equivalence-factor laws (Eqs. 20-23).</description>
  <maintainer email="maintainers@phev-energy.org">PHEV energy-management maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>phev_msgs</depend>
  <exec_depend>phev_core</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
