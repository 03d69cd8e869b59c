# tests/: GoogleTest suites under CTest. Kernel tests compare against double-precision host
# references; backward passes against finite differences.
find_package(GTest REQUIRED)
include(GoogleTest)

add_library(gcray_test_support STATIC support/test_context.cpp support/slice_pool.cpp)
target_link_libraries(gcray_test_support PUBLIC gcray_runtime GTest::gtest PRIVATE gcray_warnings)
# GoogleTest and the runtime headers, parsed once for every test executable (REUSE_FROM below):
# a test file spends most of its ~10 s compile in them, and CI builds ~60 of them. Where a test's
# flags make the header unusable, GCC falls back to reading the headers (same result, slower).
# Test code is built at -O1 (the libraries under test keep the build type's -O3): a GoogleTest
# file compiles in about half the time, and the host references it runs are small next to the
# device work. The precompiled header must be built with the same level to be usable.
set(GCRAY_TEST_OPT -O1)
target_compile_options(gcray_test_support PRIVATE ${GCRAY_TEST_OPT})
target_precompile_headers(gcray_test_support PRIVATE <gtest/gtest.h> <vector> <string>
                          <cmath> <cstdint> <functional> "${PROJECT_SOURCE_DIR}/runtime/context.hpp")
# Eigen too where the model is built: most model/, io/ and train/ tests parse it (four model
# tests measured 17.3 -> 13.7 CPU s with it); runtime and ops tests compiled no slower.
if(TARGET gcray_model)
  find_package(Eigen3 3.3 REQUIRED NO_MODULE)
  target_link_libraries(gcray_test_support PRIVATE Eigen3::Eigen)
  target_precompile_headers(gcray_test_support PRIVATE <Eigen/Core> <Eigen/Geometry>)
endif()

# PoCL compiles kernels with LLVM; keeping its cache in the build tree makes reruns fast.
# GCRAY_PROGRAM_CACHE=locks: the suite runs on a cold cache in CI, where storing program binaries
# costs more than it saves (on PoCL, reading a binary back compiles a generic work-group
# function of every kernel: 348 of the 601 kernel compiles of a cold run of the suite, none of
# them ever launched).
# The lock files still make parallel tests build each program once. The binary cache itself is
# tested in tests/runtime/test_programs.cpp.
set(GCRAY_TEST_ENV "POCL_CACHE_DIR=${CMAKE_BINARY_DIR}/pocl-cache"
                   "GCRAY_CACHE_DIR=${CMAKE_BINARY_DIR}/gcray-cache" "GCRAY_PROGRAM_CACHE=locks"
                   "POCL_MAX_PTHREAD_COUNT=2")
# Caution: gtest_discover_tests passes PROPERTIES on as one flat list, so of this list the
# GoogleTest tests get POCL_CACHE_DIR only (CMake issues 17812, 23120; escaping the semicolons
# does not survive its PRE_TEST script either). scripts/test.sh therefore exports the same
# variables (scripts/env.sh and GCRAY_PROGRAM_CACHE=locks) before it runs ctest; the tests
# added with set_tests_properties below get the whole list.

# gcray_add_test(<name> <sources...>): one executable, each TEST registered with CTest.
function(gcray_add_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE gcray_test_support GTest::gtest_main gcray_warnings)
  target_compile_options(${name} PRIVATE ${GCRAY_TEST_OPT})
  target_precompile_headers(${name} REUSE_FROM gcray_test_support)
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

# Host-side model code: geometry, scenes, metrics (not part of the kernels-only build).
if(TARGET gcray_model)
  file(GLOB GCRAY_MODEL_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/model/*.cpp)
  foreach(src IN LISTS GCRAY_MODEL_TESTS)
    get_filename_component(stem ${src} NAME_WE)
    gcray_add_test(model_${stem} ${src})
    target_link_libraries(model_${stem} PRIVATE gcray_model)
  endforeach()
  # The network's layers (model/nn) against finite differences.
  file(GLOB GCRAY_NN_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/nn/test_*.cpp)
  foreach(src IN LISTS GCRAY_NN_TESTS)
    get_filename_component(stem ${src} NAME_WE)
    gcray_add_test(nn_${stem} ${src} nn/fd_check.cpp)
    target_link_libraries(nn_${stem} PRIVATE gcray_model)
  endforeach()
  # The config tests load the shipped configs/*.toml.
  target_compile_definitions(model_test_config PRIVATE GCRAY_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  # The BVH bound tests again on the plain-array lanes that targets without SSE2 compile.
  add_executable(model_test_bvh_bounds_portable model/test_bvh_bounds.cpp)
  target_compile_definitions(model_test_bvh_bounds_portable PRIVATE GCRAY_F4_PORTABLE)
  target_link_libraries(model_test_bvh_bounds_portable PRIVATE gcray_model gcray_test_support
                        GTest::gtest_main gcray_warnings)
  gtest_discover_tests(model_test_bvh_bounds_portable TEST_PREFIX "PortableLanes."
                       DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
                       PROPERTIES ENVIRONMENT "${GCRAY_TEST_ENV}" TIMEOUT 300)
endif()

# File formats: meshes, images, cameras, marching cubes (not part of the kernels-only build).
if(TARGET gcray_io)
  file(GLOB GCRAY_IO_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/io/*.cpp)
  foreach(src IN LISTS GCRAY_IO_TESTS)
    get_filename_component(stem ${src} NAME_WE)
    gcray_add_test(io_${stem} ${src})
    target_link_libraries(io_${stem} PRIVATE gcray_io)
  endforeach()

  # safetensors against PyTorch: C++ writes, tests/reference/safetensors_io.py reads the files
  # with numpy + torch and checks every value, then writes one that C++ reads and checks. It
  # needs a python3 that imports torch and numpy (Debian: python3-torch python3-numpy); the one
  # on PATH may not (pyenv), so the first of PATH's and /usr/bin's that does is kept in
  # GCRAY_PYTHON. Without one the test reports itself skipped, saying why.
  if(NOT GCRAY_PYTHON)
    find_program(GCRAY_PYTHON3_ON_PATH python3)
    set(_gcray_python "")
    foreach(candidate IN ITEMS ${GCRAY_PYTHON3_ON_PATH} /usr/bin/python3)
      if(NOT _gcray_python AND EXISTS ${candidate})
        execute_process(COMMAND ${candidate} -c "import numpy, torch" RESULT_VARIABLE _rc
                        OUTPUT_QUIET ERROR_QUIET TIMEOUT 120)
        if(_rc EQUAL 0)
          set(_gcray_python ${candidate})
        endif()
      endif()
    endforeach()
    if(_gcray_python)
      set(GCRAY_PYTHON ${_gcray_python} CACHE FILEPATH "python3 with numpy and torch (tests/reference)")
    endif()
  endif()
  if(GCRAY_PYTHON)
    set(_gcray_python ${GCRAY_PYTHON})
  elseif(GCRAY_PYTHON3_ON_PATH)
    set(_gcray_python ${GCRAY_PYTHON3_ON_PATH}) # it exits 77 (skipped), saying what is missing
  endif()
  if(_gcray_python)
    add_test(NAME io.safetensors_pytorch
             COMMAND ${_gcray_python} ${CMAKE_CURRENT_SOURCE_DIR}/reference/safetensors_io.py
                     interop $<TARGET_FILE:io_test_safetensors>)
  else()
    add_test(NAME io.safetensors_pytorch
             COMMAND sh -c "echo 'SKIP: no python3 (install python3-numpy python3-torch)'; exit 77")
  endif()
  set_tests_properties(io.safetensors_pytorch PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300
                                                         ENVIRONMENT "${GCRAY_TEST_ENV}")
endif()

# The training loop (train/) end to end on a small network.
if(TARGET gcray_train)
  file(GLOB GCRAY_TRAIN_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/train/test_*.cpp)
  foreach(src IN LISTS GCRAY_TRAIN_TESTS)
    get_filename_component(stem ${src} NAME_WE)
    gcray_add_test(train_${stem} ${src})
    target_link_libraries(train_${stem} PRIVATE gcray_train)
  endforeach()
  # The diagnosis runs the shipped weights (weights/), whose rays give cameras.
  target_compile_definitions(train_test_diagnosis PRIVATE GCRAY_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

# The network against the independent PyTorch reference (tests/reference/): gcray dumps a case,
# check_model.py recomputes it in float64 and compares every intermediate, loss and gradient.
if(TARGET gcray_io)
  add_executable(reference_dump reference/dump_case.cpp)
  target_link_libraries(reference_dump PRIVATE gcray_io gcray_warnings)
  # tiny: eik_step as configs/tiny.toml; default: eik_step 0.05 instead of 0.01, because L_eik's
  # central differences divide f32 rounding of F by 2h (at h = 0.01 a correct f32 model differs
  # from the float64 reference by ~1.5e-4 in some gradients; at 0.05 by ~1e-5).
  function(gcray_reference_case name config)
    add_test(NAME reference.${name}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/reference/run_check.sh
                     $<TARGET_FILE:reference_dump> ${PROJECT_SOURCE_DIR}/configs/${config}
                     ${CMAKE_CURRENT_BINARY_DIR}/reference-${name} ${ARGN})
    set_tests_properties(reference.${name} PROPERTIES
                         ENVIRONMENT "${GCRAY_TEST_ENV};GCRAY_PYTHON=${_gcray_python}"
                         TIMEOUT 600 SKIP_RETURN_CODE 77)
  endfunction()
  gcray_reference_case(tiny_x0 tiny.toml --scenes 2 --views 3)
  gcray_reference_case(tiny_eps tiny.toml --scenes 2 --views 2 --prediction eps --seed 4)
  gcray_reference_case(tiny_stem tiny.toml --scenes 2 --views 2 --conv-stem 5 --seed 6)
  gcray_reference_case(default default.toml --scenes 2 --views 3 --sdf-points 64 --eik-points 32
                       --eik-step 0.05)
endif()

# The scripts behind docs/results.md's tables that compute something (plain python3).
find_program(GCRAY_SCRIPTS_PYTHON3 python3)
if(GCRAY_SCRIPTS_PYTHON3)
  add_test(NAME scripts.paired_bootstrap
           COMMAND ${GCRAY_SCRIPTS_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/scripts/paired_bootstrap_test.py
                   ${PROJECT_SOURCE_DIR}/scripts/paired_bootstrap.py)
  set_tests_properties(scripts.paired_bootstrap PROPERTIES TIMEOUT 120)
endif()

# The command-line tool's exit codes and messages (not part of the kernels-only build).
if(TARGET gcray)
  add_test(NAME cli.exit_codes COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/exit_codes.sh
                                       $<TARGET_FILE:gcray>)
  set_tests_properties(cli.exit_codes PROPERTIES ENVIRONMENT "${GCRAY_TEST_ENV}" TIMEOUT 120)
  add_test(NAME cli.render_command COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/render_command.sh
                                            $<TARGET_FILE:gcray>)
  set_tests_properties(cli.render_command PROPERTIES ENVIRONMENT "${GCRAY_TEST_ENV}" TIMEOUT 120)
  add_test(NAME cli.train_command COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/train_command.sh
           $<TARGET_FILE:gcray> ${PROJECT_SOURCE_DIR}/configs/tiny.toml)
  set_tests_properties(cli.train_command PROPERTIES ENVIRONMENT "${GCRAY_TEST_ENV}" TIMEOUT 300)
  add_test(NAME cli.eval_command COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/eval_command.sh
                                          $<TARGET_FILE:gcray>)
  set_tests_properties(cli.eval_command PROPERTIES ENVIRONMENT "${GCRAY_TEST_ENV}" TIMEOUT 120)
  add_test(NAME cli.reconstruct_command
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/reconstruct_command.sh
                   $<TARGET_FILE:gcray> ${PROJECT_SOURCE_DIR}/configs/tiny.toml)
  set_tests_properties(cli.reconstruct_command PROPERTIES ENVIRONMENT "${GCRAY_TEST_ENV}"
                                                          TIMEOUT 300)
  add_test(NAME cli.selfcheck COMMAND gcray selfcheck --profile
                                      ${CMAKE_CURRENT_BINARY_DIR}/selfcheck-trace.json)
  set_tests_properties(cli.selfcheck PROPERTIES ENVIRONMENT "${GCRAY_TEST_ENV}" TIMEOUT 300)
endif()
if(TARGET gcray)
  add_test(NAME cli.find_package COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/find_package.sh
                                         ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli.find_package PROPERTIES ENVIRONMENT "${GCRAY_TEST_ENV}" TIMEOUT 300)
endif()
