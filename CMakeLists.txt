# opspace._native, built by scikit-build-core at install (pyproject.toml). Pinocchio is used
# as header-only C++ templates (its headers, Eigen's and Boost's come from the cmeel wheels of
# the build environment); nothing is linked but Python's module interface. Only
# src/native/dynamics.cpp includes Pinocchio; the other translation units see Eigen alone, so
# the nine compile side by side in a few minutes on two cores.
cmake_minimum_required(VERSION 3.18)
project(opspace_native LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

# the cmeel prefix holding pinocchio/, eigen3/ and boost/ headers
execute_process(
  COMMAND "${Python_EXECUTABLE}" "${CMAKE_CURRENT_SOURCE_DIR}/src/native/find_headers.py"
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE OPSPACE_NATIVE_INCLUDES
  RESULT_VARIABLE OPSPACE_FIND_HEADERS)
if(NOT OPSPACE_FIND_HEADERS EQUAL 0)
  message(FATAL_ERROR "opspace: the headers of pinocchio, eigen and boost were not found "
                      "(build requirements pin and cmeel-eigen)")
endif()
message(STATUS "opspace: native headers from ${OPSPACE_NATIVE_INCLUDES}")

nanobind_add_module(_native NB_STATIC NOMINSIZE src/native/module.cpp src/native/dynamics.cpp
                    src/native/bind_stack.cpp
                    src/native/bind_channel.cpp src/native/bind_smpc.cpp
                    src/native/bind_loop.cpp src/native/bind_joint_smc.cpp
                    src/native/bind_switching.cpp src/native/bind_friction.cpp)
# no fused multiply-add contraction: the compiled paths keep the Python references' rounding
target_compile_options(_native PRIVATE -ffp-contract=off)
target_include_directories(_native SYSTEM PRIVATE ${OPSPACE_NATIVE_INCLUDES})
# what pinocchio's own CMake target defines for its users (boost's variant of 25 joints)
target_compile_definitions(_native PRIVATE BOOST_MPL_LIMIT_LIST_SIZE=30
                           BOOST_MPL_LIMIT_VECTOR_SIZE=30 BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS
                           BOOST_FUSION_INVOKE_MAX_ARITY=12)
install(TARGETS _native LIBRARY DESTINATION opspace)
