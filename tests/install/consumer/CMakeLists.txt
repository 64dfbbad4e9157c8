# A downstream project of an installed gmmx (tests/install/run_consumer).
cmake_minimum_required(VERSION 3.25)
project(gmmx_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(gmmx 0.1 REQUIRED)
if(NOT EXISTS "${gmmx_EXECUTABLE}" OR NOT EXISTS "${gmmx_SCRIPTS_DIR}/plot_run.py")
  message(FATAL_ERROR "gmmxConfig.cmake: gmmx_EXECUTABLE or gmmx_SCRIPTS_DIR does not point into the install")
endif()
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE gmmx::gmmx)
target_compile_options(consumer PRIVATE -Wall -Wextra -Werror)
