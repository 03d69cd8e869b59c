# examples/: the gcray command-line tool and small programs built on the library.
include(GNUInstallDirs)
file(GLOB GCRAY_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/gcray/*.cpp)
add_executable(gcray ${GCRAY_CLI_SOURCES})
target_link_libraries(gcray PRIVATE gcray_runtime gcray_warnings)
# Most of the tool's files are selfchecks on the runtime: its context parsed once.
target_precompile_headers(gcray PRIVATE <vector> <string> <functional> <cmath> <algorithm>
                          "${PROJECT_SOURCE_DIR}/runtime/context.hpp")
foreach(lib gcray_model gcray_io gcray_train)
  if(TARGET ${lib})
    target_link_libraries(gcray PRIVATE ${lib})
  endif()
endforeach()
install(TARGETS gcray RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# `gcray reconstruct` finds the shipped model of the tree it was built from unless told otherwise.
target_compile_definitions(gcray PRIVATE GCRAY_DEFAULT_WEIGHTS="${PROJECT_SOURCE_DIR}/weights")
