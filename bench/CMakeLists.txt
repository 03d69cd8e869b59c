# bench/: benchmark programs that time our kernels beside peers (OpenBLAS on the host, CLBlast on
# the same OpenCL device, CGAL for mesh distance) in one run. Each bench/<name>.cpp becomes the program bench_<name>.
find_package(CLBlast REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(OPENBLAS REQUIRED IMPORTED_TARGET openblas)
# CGAL's AABB tree is the peer of our point-mesh distance (optional: header-only, Debian
# libcgal-dev). Missing, the bench still builds but times ours alone: say so at configure time.
find_package(CGAL QUIET)
if(NOT CGAL_FOUND)
  message(WARNING "CGAL not found: bench_mesh_distance will run without its CGAL peer (CGAL's "
                  "AABB-tree distance). Install it with: apt-get install libcgal-dev")
endif()

add_library(gcray_bench_support STATIC support/bench_util.cpp)
# OpenBLAS is public: the support library sets its thread count for every bench's host peers.
target_link_libraries(gcray_bench_support PUBLIC gcray_runtime PkgConfig::OPENBLAS
                      PRIVATE gcray_warnings)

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
# bench_model runs the PyTorch peer from the source tree (tests/reference/bench_torch.py).
if(TARGET bench_model)
  target_compile_definitions(bench_model PRIVATE GCRAY_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
if(CGAL_FOUND AND TARGET bench_mesh_distance)
  target_link_libraries(bench_mesh_distance PRIVATE CGAL::CGAL)
  target_compile_definitions(bench_mesh_distance PRIVATE GCRAY_HAVE_CGAL)
endif()
