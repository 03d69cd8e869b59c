# runtime/: devices, programs, tensors, launches, profiling, errors, and the op launchers in
# runtime/ops/ for the kernels in kernels/. Depends on nothing but OpenCL.
set(GCRAY_EMBEDDED_KERNELS_CPP ${CMAKE_BINARY_DIR}/generated/embedded_kernels.cpp)
add_custom_command(
  OUTPUT ${GCRAY_EMBEDDED_KERNELS_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${GCRAY_EMBEDDED_KERNELS_CPP} "-DSOURCES=${GCRAY_KERNEL_FILES}"
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_kernels.cmake
  DEPENDS ${GCRAY_KERNEL_FILES} ${PROJECT_SOURCE_DIR}/cmake/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernels"
  VERBATIM)

# The shipped tuning database (measured per-device kernel parameters, runtime/tuning_db.hpp).
set(GCRAY_TUNING_FILE ${CMAKE_CURRENT_SOURCE_DIR}/tuning/devices.tuning)
set(GCRAY_EMBEDDED_TUNING_CPP ${CMAKE_BINARY_DIR}/generated/embedded_tuning.cpp)
add_custom_command(
  OUTPUT ${GCRAY_EMBEDDED_TUNING_CPP}
  COMMAND ${CMAKE_COMMAND} -DINPUT=${GCRAY_TUNING_FILE} -DOUTPUT=${GCRAY_EMBEDDED_TUNING_CPP}
          -DSYMBOL=kShippedTuning -P ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  DEPENDS ${GCRAY_TUNING_FILE} ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  COMMENT "Embedding the tuning database"
  VERBATIM)

file(GLOB GCRAY_RUNTIME_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/ops/*.cpp)
add_library(gcray_runtime STATIC ${GCRAY_RUNTIME_SOURCES} ${GCRAY_EMBEDDED_KERNELS_CPP}
                                 ${GCRAY_EMBEDDED_TUNING_CPP})
add_library(gcray::runtime ALIAS gcray_runtime)
# Sources include "runtime/...": from the source tree when building, from include/gcray when
# installed (so both "runtime/context.hpp" and "gcray/runtime/context.hpp" work for users).
target_include_directories(gcray_runtime PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
                                                $<INSTALL_INTERFACE:include/gcray>
                                                $<INSTALL_INTERFACE:include>)
target_link_libraries(gcray_runtime PUBLIC OpenCL::OpenCL PRIVATE $<BUILD_INTERFACE:gcray_warnings>)
target_compile_definitions(gcray_runtime PUBLIC CL_TARGET_OPENCL_VERSION=120
                                                CL_USE_DEPRECATED_OPENCL_1_2_APIS)
set_target_properties(gcray_runtime PROPERTIES POSITION_INDEPENDENT_CODE ON EXPORT_NAME runtime)
# The OpenCL C++ bindings and the context, parsed once for the library rather than in each file
# (a clean build is what CI pays for: docs/ci.md).
target_precompile_headers(gcray_runtime PRIVATE <vector> <string> <map> <cstdint>
                          "${PROJECT_SOURCE_DIR}/runtime/context.hpp")

include(GNUInstallDirs)
install(TARGETS gcray_runtime EXPORT gcrayTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/gcray/runtime
        FILES_MATCHING PATTERN "*.hpp")
