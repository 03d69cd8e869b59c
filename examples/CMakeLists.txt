# examples/: the gcray command-line tool and small programs built on the library.
include(GNUInstallDirs)
file(GLOB GCRAY_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/gcray/*.cpp)
add_executable(gcray ${GCRAY_CLI_SOURCES})
target_link_libraries(gcray PRIVATE gcray_runtime gcray_warnings)
install(TARGETS gcray RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
