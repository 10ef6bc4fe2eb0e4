cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development)

# The PyPI wheels' exported Python targets name the include folder of the machine that built
# them (/opt/python/...): point them at this interpreter's headers.
foreach(dep geometry_msgs std_msgs builtin_interfaces)
  set(tgt ${dep}::${dep}__rosidl_generator_py)
  if(TARGET ${tgt})
    get_target_property(dirs ${tgt} INTERFACE_INCLUDE_DIRECTORIES)
    list(FILTER dirs EXCLUDE REGEX "^/opt/python/")
    list(APPEND dirs ${Python3_INCLUDE_DIRS})
    set_target_properties(${tgt} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${dirs}")
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME} "msg/TFMessage.msg" DEPENDENCIES geometry_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
