# gcray: pose-free multi-view reconstruction (GCRayDiffusion) on OpenCL.
cmake_minimum_required(VERSION 3.25)
project(gcray VERSION 0.1.0 LANGUAGES C CXX)

# GCRAY_KERNELS_ONLY builds runtime/ + kernels/ + their tests and needs nothing but OpenCL and a
# compiler, so a bare accelerator machine can run the kernel suite.
option(GCRAY_KERNELS_ONLY "Build only runtime/, kernels/ and their tests" OFF)
option(GCRAY_BUILD_TESTS "Build the GoogleTest suite" ON)
option(GCRAY_BUILD_BENCH "Build bench/ programs (needs OpenBLAS and CLBlast)" ON)
option(GCRAY_WERROR "Treat warnings as errors" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_package(OpenCL REQUIRED)

# One place for the warning set so every target is built the same way.
add_library(gcray_warnings INTERFACE)
target_compile_options(gcray_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
                       -Wno-sign-conversion)
if(GCRAY_WERROR)
  target_compile_options(gcray_warnings INTERFACE -Werror)
endif()

add_subdirectory(kernels)
add_subdirectory(runtime)

if(NOT GCRAY_KERNELS_ONLY)
  add_subdirectory(model)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/io/CMakeLists.txt)
    add_subdirectory(io)
    add_subdirectory(train)
  endif()
  add_subdirectory(examples)
  if(GCRAY_BUILD_BENCH)
    add_subdirectory(bench)
  endif()
endif()

# The CMake package: find_package(gcray) in other projects gives gcray::runtime.
include(CMakePackageConfigHelpers)
include(GNUInstallDirs)
set(GCRAY_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/gcray)
install(EXPORT gcrayTargets NAMESPACE gcray:: DESTINATION ${GCRAY_CMAKE_DIR})
configure_package_config_file(cmake/gcrayConfig.cmake.in ${CMAKE_BINARY_DIR}/gcrayConfig.cmake
                              INSTALL_DESTINATION ${GCRAY_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_BINARY_DIR}/gcrayConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/gcrayConfig.cmake ${CMAKE_BINARY_DIR}/gcrayConfigVersion.cmake
        DESTINATION ${GCRAY_CMAKE_DIR})

if(GCRAY_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
