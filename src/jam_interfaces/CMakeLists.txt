cmake_minimum_required(VERSION 3.16)
project(jam_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(unique_identifier_msgs REQUIRED)

# The ROS 2 PyPI wheels export <pkg>::<pkg>__rosidl_generator_py targets whose include
# directories name the wheel builder's Python and NumPy headers, which do not exist here.
# Drop the missing entries and add this interpreter's own. On a regular ROS 2 install every
# path exists, so nothing below changes anything there.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
foreach(_dep builtin_interfaces std_msgs geometry_msgs nav_msgs service_msgs action_msgs unique_identifier_msgs)
  set(_target "${_dep}::${_dep}__rosidl_generator_py")
  if(TARGET ${_target})
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(_dirs)
      set(_kept "")
      set(_dropped FALSE)
      foreach(_dir IN LISTS _dirs)
        if(_dir MATCHES "^\\$<" OR EXISTS "${_dir}")
          list(APPEND _kept "${_dir}")
        else()
          set(_dropped TRUE)
        endif()
      endforeach()
      if(_dropped)
        list(APPEND _kept ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
        set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
        message(STATUS "jam_interfaces: replaced non-existent include dirs of ${_target}")
      endif()
    endif()
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ValveCommand.msg"
  "msg/ValveState.msg"
  "msg/FiberStiffness.msg"
  "msg/FiberStiffnessArray.msg"
  "msg/SegmentState.msg"
  "msg/ActuatorState.msg"
  "msg/MembraneState.msg"
  "msg/PlanStep.msg"
  "msg/Plan.msg"
  "msg/ShapeTarget.msg"
  "msg/ExecutionState.msg"
  "srv/Solve.srv"
  "action/ReachTarget.action"
  "action/FollowPath.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs nav_msgs action_msgs unique_identifier_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
