# Optional ROS 1 support from Debian's packages (docs/ros.md): the bag reader of `gmmx map --bag`
# (librosbag-dev, libtf2-dev and the message headers) and the gmmx_node (libroscpp-dev). Each part
# is built when its packages are present and reports "skipped" with what is missing otherwise.
# ROS 1's message headers need C++17 (they use std::allocator<void>::rebind, removed in C++20), so
# the translation units that include them build as C++17 and export ROS-free headers.

set(GMMX_HAVE_ROSBAG OFF)
set(GMMX_HAVE_ROSCPP OFF)
option(GMMX_WITH_ROS "Build the ROS 1 bag reader and gmmx_node when Debian's ROS packages are present" ON)
if(NOT GMMX_WITH_ROS)
  message(STATUS "gmmx: ROS bag support and gmmx_node skipped (GMMX_WITH_ROS=OFF)")
  return()
endif()

# Debian installs ROS 2's pluginlib (which rosbag/bag.h includes) and its dependencies under nested
# include directories.
set(_gmmx_ros_headers
  rosbag/bag.h tf2/buffer_core.h sensor_msgs/PointCloud2.h nav_msgs/Odometry.h geometry_msgs/PoseStamped.h
  tf2_msgs/TFMessage.h)
set(_gmmx_ros_nested pluginlib class_loader rcpputils rcutils ament_index_cpp)
set(_gmmx_ros_libs rosbag_storage rostime cpp_common roscpp_serialization console_bridge roslz4 tf2 boost_filesystem)

set(_gmmx_ros_missing "")
set(GMMX_ROS_INCLUDE_DIRS "")
foreach(h IN LISTS _gmmx_ros_headers)
  string(MAKE_C_IDENTIFIER "${h}" _id)
  find_path(GMMX_ROS_INC_${_id} ${h})
  if(GMMX_ROS_INC_${_id})
    list(APPEND GMMX_ROS_INCLUDE_DIRS ${GMMX_ROS_INC_${_id}})
  else()
    list(APPEND _gmmx_ros_missing ${h})
  endif()
endforeach()
foreach(d IN LISTS _gmmx_ros_nested)
  find_path(GMMX_ROS_NESTED_${d} ${d} PATH_SUFFIXES ${d})
  if(GMMX_ROS_NESTED_${d})
    list(APPEND GMMX_ROS_INCLUDE_DIRS ${GMMX_ROS_NESTED_${d}})
  else()
    list(APPEND _gmmx_ros_missing "include/${d}/${d}")
  endif()
endforeach()
set(GMMX_ROSBAG_LIBRARIES "")
foreach(l IN LISTS _gmmx_ros_libs)
  find_library(GMMX_ROS_LIB_${l} ${l})
  if(GMMX_ROS_LIB_${l})
    list(APPEND GMMX_ROSBAG_LIBRARIES ${GMMX_ROS_LIB_${l}})
  else()
    list(APPEND _gmmx_ros_missing lib${l})
  endif()
endforeach()
list(REMOVE_DUPLICATES GMMX_ROS_INCLUDE_DIRS)

if(_gmmx_ros_missing)
  message(STATUS "gmmx: ROS bag support skipped (missing: ${_gmmx_ros_missing}; tools/setup installs librosbag-dev "
                 "and libtf2-dev): gmmx map --bag and the bag tests are not built")
  return()
endif()
set(GMMX_HAVE_ROSBAG ON)
message(STATUS "gmmx: ROS bag support found (rosbag_storage, tf2)")

# The C++17 reader (sees ROS) and the C++20 source over it (sees gmmx).
add_library(gmmx_ros_bag_reader STATIC pipeline/ros/bag_reader.cpp)
set_target_properties(gmmx_ros_bag_reader PROPERTIES CXX_STANDARD 17)
target_include_directories(gmmx_ros_bag_reader PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(gmmx_ros_bag_reader SYSTEM PRIVATE ${GMMX_ROS_INCLUDE_DIRS})
target_link_libraries(gmmx_ros_bag_reader PUBLIC Eigen3::Eigen PRIVATE ${GMMX_ROSBAG_LIBRARIES})
gmmx_set_target_properties(gmmx_ros_bag_reader)

add_library(gmmx_ros_bag STATIC pipeline/ros/bag_source.cpp)
target_link_libraries(gmmx_ros_bag PUBLIC gmmx_pipeline gmmx_ros_bag_reader)
target_compile_definitions(gmmx_ros_bag PUBLIC GMMX_HAVE_ROSBAG=1)
gmmx_set_target_properties(gmmx_ros_bag)

# gmmx_node (roscpp): the mapping behind a ROS-free interface (C++20) and the node itself (C++17).
set(_gmmx_node_headers ros/ros.h std_srvs/Empty.h visualization_msgs/MarkerArray.h std_msgs/UInt8MultiArray.h nav_msgs/Path.h)
set(_gmmx_node_libs roscpp rosconsole xmlrpcpp)
set(_gmmx_node_missing "")
foreach(h IN LISTS _gmmx_node_headers)
  string(MAKE_C_IDENTIFIER "${h}" _id)
  find_path(GMMX_ROS_INC_${_id} ${h})
  if(NOT GMMX_ROS_INC_${_id})
    list(APPEND _gmmx_node_missing ${h})
  endif()
endforeach()
set(GMMX_ROSCPP_LIBRARIES ${GMMX_ROSBAG_LIBRARIES})
foreach(l IN LISTS _gmmx_node_libs)
  find_library(GMMX_ROS_LIB_${l} ${l})
  if(GMMX_ROS_LIB_${l})
    list(APPEND GMMX_ROSCPP_LIBRARIES ${GMMX_ROS_LIB_${l}})
  else()
    list(APPEND _gmmx_node_missing lib${l})
  endif()
endforeach()
if(_gmmx_node_missing)
  message(STATUS "gmmx: gmmx_node skipped (missing: ${_gmmx_node_missing}; tools/setup installs libroscpp-dev and the "
                 "message packages)")
  return()
endif()
set(GMMX_HAVE_ROSCPP ON)
message(STATUS "gmmx: gmmx_node will be built (roscpp found)")

add_library(gmmx_node_core STATIC tools/gmmx_node/node_core.cpp)
target_link_libraries(gmmx_node_core PUBLIC gmmx_pipeline)
gmmx_set_target_properties(gmmx_node_core)

add_executable(gmmx_node tools/gmmx_node/gmmx_node.cpp)
set_target_properties(gmmx_node PROPERTIES CXX_STANDARD 17)
target_include_directories(gmmx_node SYSTEM PRIVATE ${GMMX_ROS_INCLUDE_DIRS})
target_link_libraries(gmmx_node PRIVATE gmmx_node_core ${GMMX_ROSCPP_LIBRARIES})
gmmx_set_target_properties(gmmx_node)

# Installed as a ROS package without catkin (docs/ros.md): bin/gmmx_node, and share/gmmx with the
# package.xml, the launch file and a link to the node, where roslaunch looks for it once
# ROS_PACKAGE_PATH includes the install's share folder.
include(GNUInstallDirs)
install(TARGETS gmmx_node RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT cli)
install(FILES ${PROJECT_SOURCE_DIR}/tools/gmmx_node/package.xml DESTINATION ${CMAKE_INSTALL_DATADIR}/gmmx COMPONENT cli)
install(FILES ${PROJECT_SOURCE_DIR}/tools/gmmx_node/gmmx_node.launch DESTINATION ${CMAKE_INSTALL_DATADIR}/gmmx/launch
        COMPONENT cli)
install(CODE "file(CREATE_LINK ../../${CMAKE_INSTALL_BINDIR}/gmmx_node
                \"\$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_DATADIR}/gmmx/gmmx_node\" SYMBOLIC)"
        COMPONENT cli)
