# model/: host-side geometry (rays and cameras, Eigen; homography through OpenCV), scene objects,
# metrics, and later the layers, model, trainer and inference pipeline on top of runtime/.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core calib3d)
# The network config (model/net/config.cpp): TOML files through toml++ (Debian's
# libtomlplusplus-dev is its compiled form, a shared library), JSON checkpoint metadata through
# nlohmann_json (header-only).
find_package(tomlplusplus 3 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

file(GLOB_RECURSE GCRAY_MODEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(gcray_model STATIC ${GCRAY_MODEL_SOURCES})
add_library(gcray::model ALIAS gcray_model)
target_link_libraries(gcray_model PUBLIC gcray_runtime Eigen3::Eigen ${OpenCV_LIBS}
                                  PRIVATE tomlplusplus::tomlplusplus nlohmann_json::nlohmann_json
                                          $<BUILD_INTERFACE:gcray_warnings>)
target_include_directories(gcray_model SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
set_target_properties(gcray_model PROPERTIES LINKER_LANGUAGE CXX)
# Eigen and the runtime's context are half of a typical model/ file's compile: parsed once.
target_precompile_headers(gcray_model PRIVATE <Eigen/Core> <Eigen/Geometry> <vector> <string>
                          <cmath> <algorithm> <functional> "${PROJECT_SOURCE_DIR}/runtime/context.hpp")
