# The robot-node example against libfastslow_capi, linked from the cargo build:
#
#   cargo build --release -p fastslow-capi                 # target/release/libfastslow_capi.{so,a}
#   cmake -S examples/cpp -B build/cpp && cmake --build build/cpp
#   build/cpp/robot_node --emulated --map /tmp/corridor.fsdb --seconds 20
#
# FASTSLOW_LIB_DIR points elsewhere for another cargo target directory; FASTSLOW_STATIC=ON links
# the static library. A project of its own copies the `fastslow::capi` target below.
cmake_minimum_required(VERSION 3.16)
project(fastslow_robot_node LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

get_filename_component(_fastslow_root "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
set(FASTSLOW_INCLUDE_DIR "${_fastslow_root}/include" CACHE PATH "directory holding fastslow.h")
set(FASTSLOW_LIB_DIR "${_fastslow_root}/target/release" CACHE PATH
    "directory holding libfastslow_capi.so and libfastslow_capi.a (cargo build --release -p fastslow-capi)")
option(FASTSLOW_STATIC "link libfastslow_capi.a instead of libfastslow_capi.so" OFF)

find_package(Threads REQUIRED)
if(FASTSLOW_STATIC)
  find_library(FASTSLOW_LIBRARY NAMES libfastslow_capi.a PATHS "${FASTSLOW_LIB_DIR}" NO_DEFAULT_PATH)
  add_library(fastslow::capi STATIC IMPORTED)
  # What the Rust standard library and the vendored libusb need from the system.
  set_target_properties(fastslow::capi PROPERTIES
    INTERFACE_LINK_LIBRARIES "Threads::Threads;${CMAKE_DL_LIBS};m")
else()
  find_library(FASTSLOW_LIBRARY NAMES fastslow_capi PATHS "${FASTSLOW_LIB_DIR}" NO_DEFAULT_PATH)
  add_library(fastslow::capi SHARED IMPORTED)
  # cargo's cdylib has no SONAME: link it by name, find it at run time through the RPATH.
  set_target_properties(fastslow::capi PROPERTIES IMPORTED_NO_SONAME TRUE)
endif()
if(NOT FASTSLOW_LIBRARY)
  message(FATAL_ERROR "libfastslow_capi not found in ${FASTSLOW_LIB_DIR}: "
                      "run `cargo build --release -p fastslow-capi` or set FASTSLOW_LIB_DIR")
endif()
set_target_properties(fastslow::capi PROPERTIES
  IMPORTED_LOCATION "${FASTSLOW_LIBRARY}"
  INTERFACE_INCLUDE_DIRECTORIES "${FASTSLOW_INCLUDE_DIR}")

add_executable(robot_node robot_node.cpp)
target_compile_options(robot_node PRIVATE -Wall -Wextra -Werror)
target_link_libraries(robot_node PRIVATE fastslow::capi)
if(NOT FASTSLOW_STATIC)
  set_target_properties(robot_node PROPERTIES BUILD_RPATH "${FASTSLOW_LIB_DIR}")
endif()
