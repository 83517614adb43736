<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pgnn_ffw_ros</name>
  <version>0.2.0</version>
  <description>
    Physics-guided neural-network feedforward for motion systems (Kon et al., orthogonal
    projection-based approach): a trainer node, a feedforward node, a simulated closed-loop
    Stribeck plant, a fourth-order reference and excitation generator, and a recorder.
  </description>
  <maintainer email="maintainers@pgnn-ffw-ros.dev">pgnn_ffw_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- rosdistro defines no python3-torch key yet: `rosdep install` takes skip-keys python3-torch, and pip
       installs torch (README, "On a ROS 2 Jazzy install"). -->
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- safetensors and rosbags have no rosdep keys: pip installs them too (colcon does not install
       setup.py's install_requires). -->

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>ament_xmllint</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
