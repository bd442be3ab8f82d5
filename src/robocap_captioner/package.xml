<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>robocap_captioner</name>
  <version>0.1.0</version>
  <description>LSTM encoder-decoder captioner (with and without attention) publishing robot behaviour captions.</description>
  <maintainer email="robocap@example.com">robocap developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>robocap_msgs_py</exec_depend>
  <exec_depend>robocap_data</exec_depend>
  <exec_depend>robocap_segmenter</exec_depend>
  <!-- robocap_sim is not a dependency: the captioner trains from datasets and bags without the simulator. Only
       train and evaluate with the generate option, verify_bundle, and the demo, soak and live benchmark (which
       start the robocap_sim node) use it, when the workspace has it. -->
  <exec_depend>rclpy</exec_depend>
  <!-- for launch/robocap.launch.py (ros2 launch) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-psutil</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
