# A program built against an installed dishmotion, the way a user's project would (CI builds it).
cmake_minimum_required(VERSION 3.25)
project(dishmotion_find_package_example LANGUAGES CXX)
find_package(dishmotion 0.1 REQUIRED)
add_executable(point_feed main.cpp)
target_link_libraries(point_feed PRIVATE dishmotion::dishmotion)
