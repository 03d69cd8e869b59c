# tests/: GoogleTest suites under CTest. Kernel tests compare against double-precision host
# references; backward passes against finite differences.
find_package(GTest REQUIRED)
include(GoogleTest)

add_library(gcray_test_support STATIC support/test_context.cpp)
target_link_libraries(gcray_test_support PUBLIC gcray_runtime GTest::gtest PRIVATE gcray_warnings)

# PoCL compiles kernels with LLVM; keeping its cache in the build tree makes reruns fast.
set(GCRAY_TEST_ENV "POCL_CACHE_DIR=${CMAKE_BINARY_DIR}/pocl-cache" "POCL_MAX_PTHREAD_COUNT=2")

# gcray_add_test(<name> <sources...>): one executable, each TEST registered with CTest.
function(gcray_add_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE gcray_test_support GTest::gtest_main gcray_warnings)
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
                       PROPERTIES ENVIRONMENT "${GCRAY_TEST_ENV}" TIMEOUT 300)
endfunction()

file(GLOB GCRAY_RUNTIME_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/runtime/*.cpp)
foreach(src IN LISTS GCRAY_RUNTIME_TESTS)
  get_filename_component(stem ${src} NAME_WE)
  gcray_add_test(runtime_${stem} ${src})
endforeach()

file(GLOB GCRAY_OPS_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/ops/*.cpp)
foreach(src IN LISTS GCRAY_OPS_TESTS)
  get_filename_component(stem ${src} NAME_WE)
  gcray_add_test(ops_${stem} ${src})
endforeach()
