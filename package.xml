<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uwoc_ros</name>
  <version>0.1.0</version>
  <description>
    Alignment control of an underwater LED/photodiode optical link: scanning EKF, tracking MPC
    (Alalwan, Albalawi, Laleg-Kirati 2021), LQR, PID and P controllers, a water-channel simulator,
    rosbag2-compatible MCAP recording and offline scoring.
  </description>
  <maintainer email="uwoc-ros@users.noreply.github.com">uwoc_ros developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <!-- Only what the code imports or names (checked by test/test_package.py), each by a rosdep
       key that exists. osqp, mcap and dask have no rosdep key: a full-install user installs
       them with `pip install -r requirements-ros.txt` (README). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-filterpy-pip</test_depend>
  <test_depend>python3-cvxpy-pip</test_depend>
  <test_depend>mcap-ros2-support</test_depend>
  <test_depend>python3-ruff-pip</test_depend>
  <test_depend>python3-websockets</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
