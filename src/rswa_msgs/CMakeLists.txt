cmake_minimum_required(VERSION 3.16)
project(rswa_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TransitionBatch.msg"
  "msg/PolicyWeights.msg"
  "msg/LearnerStats.msg"
  "msg/ActorStatus.msg"
  "msg/EpisodeReturn.msg"
  "msg/FlowControl.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

# The pip ROS 2 wheels (ros-*-cpp, ros-*-msgs) export *__rosidl_generator_py targets whose
# include dirs point at the wheel build host (/opt/python/cp311-cp311/...). Replace them
# with this interpreter's Python and NumPy headers. A native ROS install is untouched.
find_package(Python3 COMPONENTS Interpreter Development NumPy)
get_property(_rswa_dirs DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_tgt IN LISTS _rswa_dirs)
  get_target_property(_inc ${_tgt} INTERFACE_INCLUDE_DIRECTORIES)
  if(_inc AND "${_inc}" MATCHES "/opt/python/")
    list(FILTER _inc EXCLUDE REGEX "^/opt/python/")
    list(APPEND _inc ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
    set_target_properties(${_tgt} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_inc}")
  endif()
endforeach()
