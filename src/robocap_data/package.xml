<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>robocap_data</name>
  <version>0.1.0</version>
  <description>robocap's data without the simulator: action ground truth, the caption language (vocabulary, parser, grading), the dataset format, rosbag2 bags (record, replay, bags to datasets), the frame stream (intake and resampling of sensor messages, action boundaries) and the model bundle container.</description>
  <maintainer email="robocap@example.com">robocap developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>robocap_msgs_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- videos only, imported when one is written -->
  <exec_depend>python3-opencv</exec_depend>
  <!-- rosbags (pip, pinned in requirements.txt): rosbag2 MCAP/sqlite3 reading and writing -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
