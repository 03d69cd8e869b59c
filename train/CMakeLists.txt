# train/: the training program's library (issue 9): data batches, the loop with its schedule,
# EMA, validation, logs, curves and checkpoints. It sits above io/ (checkpoints, shards) and
# model/ (the network), and below the `gcray train` command.
find_package(OpenCV REQUIRED COMPONENTS core imgproc)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)

file(GLOB GCRAY_TRAIN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(gcray_train STATIC ${GCRAY_TRAIN_SOURCES})
add_library(gcray::train ALIAS gcray_train)
target_link_libraries(gcray_train PUBLIC gcray_io Threads::Threads
                                  PRIVATE ${OpenCV_LIBS} nlohmann_json::nlohmann_json
                                          $<BUILD_INTERFACE:gcray_warnings>)
set_target_properties(gcray_train PROPERTIES LINKER_LANGUAGE CXX)
# No precompiled header here: one measured 50.1 -> 48.7 CPU s for the nine files and cost 6.9 s
# to build (docs/ci.md), so it did not pay.
