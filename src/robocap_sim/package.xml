<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>robocap_sim</name>
  <version>0.1.0</version>
  <description>pybullet simulator of an HSR-like home robot performing five actions, and the training-data generator.</description>
  <maintainer email="robocap@example.com">robocap developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>robocap_msgs_py</exec_depend>
  <!-- the dataset format and the caption vocabulary the generator writes with -->
  <exec_depend>robocap_data</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <!-- pybullet (pip, pinned in requirements.txt): physics and rendering -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
