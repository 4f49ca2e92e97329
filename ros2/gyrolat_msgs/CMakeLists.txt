# gyrolat_msgs: the message of gyrolat-ros2's gyrolat/latitude, for a ROS 2 workspace
# (colcon build --packages-select gyrolat_msgs). gyrolat-ros2 itself needs none of ROS.
cmake_minimum_required(VERSION 3.8)
project(gyrolat_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Latitude.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
