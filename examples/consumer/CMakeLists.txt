# A project using the installed surfront package, as a user's would.
cmake_minimum_required(VERSION 3.22)
project(surfront_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(surfront REQUIRED)
# The whole library.
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE surfront::surfront)
# The same program against the one layer it uses (and the layers below it): every layer is a target.
add_executable(consumer_visibility main.cpp)
target_link_libraries(consumer_visibility PRIVATE surfront::visibility)
