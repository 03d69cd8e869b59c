# A separate project that uses an installed gcray through find_package (built by a test).
cmake_minimum_required(VERSION 3.25)
project(gcray_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(gcray REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE gcray::runtime)
