# bench/: benchmark programs that time our kernels beside peers (OpenBLAS on the host, CLBlast on
# the same OpenCL device) in one run. Each bench/<name>.cpp becomes the program bench_<name>.
find_package(CLBlast REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(OPENBLAS REQUIRED IMPORTED_TARGET openblas)

add_library(gcray_bench_support STATIC support/bench_util.cpp)
target_link_libraries(gcray_bench_support PUBLIC gcray_runtime PRIVATE gcray_warnings)

file(GLOB GCRAY_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src IN LISTS GCRAY_BENCH_SOURCES)
  get_filename_component(stem ${src} NAME_WE)
  add_executable(bench_${stem} ${src})
  target_link_libraries(bench_${stem} PRIVATE gcray_bench_support clblast PkgConfig::OPENBLAS
                                              gcray_warnings)
  # Stage benchmarks (rendering, mesh distance) use the host-side model and file formats.
  foreach(lib gcray_model gcray_io)
    if(TARGET ${lib})
      target_link_libraries(bench_${stem} PRIVATE ${lib})
    endif()
  endforeach()
endforeach()
