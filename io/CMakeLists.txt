# io/: file formats on the host. Meshes go through VTK (PLY, OBJ, STL; OFF by our own parser,
# since Assimp's OFF importer clamps bad indices instead of failing) and marching cubes is VTK's
# vtkFlyingEdges3D. Only the VTK modules used here are requested, to keep linking and installs small.
find_package(VTK 9 REQUIRED COMPONENTS CommonCore CommonDataModel CommonExecutionModel FiltersCore
                                       IOPLY IOGeometry)

# Images through OpenCV; cameras as JSON through nlohmann_json (header-only).
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(nlohmann_json 3 REQUIRED)

file(GLOB_RECURSE GCRAY_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(gcray_io STATIC ${GCRAY_IO_SOURCES})
add_library(gcray::io ALIAS gcray_io)
target_link_libraries(gcray_io PUBLIC gcray_model
                               PRIVATE ${OpenCV_LIBS} nlohmann_json::nlohmann_json VTK::CommonCore VTK::CommonDataModel VTK::CommonExecutionModel
                                       VTK::FiltersCore VTK::IOPLY VTK::IOGeometry
                                       $<BUILD_INTERFACE:gcray_warnings>)
set_target_properties(gcray_io PROPERTIES LINKER_LANGUAGE CXX)
# nlohmann/json and Eigen are most of a typical io/ file's compile: parsed once.
target_precompile_headers(gcray_io PRIVATE <nlohmann/json.hpp> <Eigen/Core> <Eigen/Geometry>
                          <filesystem> <vector> <string> <sstream> <cmath> <algorithm>
                          "${PROJECT_SOURCE_DIR}/runtime/context.hpp")
