# The Cheetah-Software bridge: C++17 on Debian's LCM (liblcm-dev, lcm-gen from liblcm-bin).
#
#   cmake -S bridge -B build/bridge && cmake --build build/bridge && ctest --test-dir build/bridge
#
# The message classes are generated at build time from ../lcm_types/*.lcm, the same files the
# committed Python bindings come from, so the C++ and Python sides cannot drift apart.
cmake_minimum_required(VERSION 3.20)  # ctest --test-dir needs 3.20; Debian 12 ships 3.25
project(cheetah_bridge LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

# Debian's lcm-gen first (/usr/bin), then any other on PATH.
find_program(LCM_GEN lcm-gen PATHS /usr/bin NO_DEFAULT_PATH)
find_program(LCM_GEN lcm-gen)
find_path(LCM_INCLUDE_DIR lcm/lcm-cpp.hpp)
find_library(LCM_LIBRARY lcm)
if(NOT LCM_GEN OR NOT LCM_INCLUDE_DIR OR NOT LCM_LIBRARY)
  message(FATAL_ERROR "LCM not found (lcm-gen: ${LCM_GEN}, header: ${LCM_INCLUDE_DIR}, library: ${LCM_LIBRARY}). "
                      "Install Debian's LCM: sudo apt-get install -y liblcm-dev liblcm-bin")
endif()

set(LCM_TYPE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../lcm_types)
set(GENERATED_DIR ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(LCM_TYPES robot_state_t velocity_command_t command_tape_t adapter_status_t ground_truth_t)
set(LCM_SOURCES)
set(LCM_HEADERS)
foreach(type ${LCM_TYPES})
  list(APPEND LCM_SOURCES ${LCM_TYPE_DIR}/${type}.lcm)
  list(APPEND LCM_HEADERS ${GENERATED_DIR}/cheetah_lcm/${type}.hpp)
endforeach()
add_custom_command(
  OUTPUT ${LCM_HEADERS}
  COMMAND ${LCM_GEN} --cpp --cpp-std c++11 --cpp-hpath ${GENERATED_DIR} ${LCM_SOURCES}
  DEPENDS ${LCM_SOURCES}
  COMMENT "lcm-gen --cpp: ${LCM_TYPES}")
add_custom_target(cheetah_lcm_types DEPENDS ${LCM_HEADERS})

add_library(cheetah_bridge STATIC src/command_mux.cpp src/safety.cpp src/wire.cpp src/robot_bridge.cpp
            src/operator_watchdog.cpp)
add_dependencies(cheetah_bridge cheetah_lcm_types)
target_include_directories(cheetah_bridge PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(cheetah_bridge SYSTEM PUBLIC ${GENERATED_DIR} ${LCM_INCLUDE_DIR})
target_link_libraries(cheetah_bridge PUBLIC ${LCM_LIBRARY})
# lcm_coretypes.h (liblcm 1.3.1) reads and writes doubles through int64_t pointers. Under GCC's
# strict aliasing at -O2 and above, a decoded velocity_command_t kept its zero-initialised
# command (tests/test_bridge.py caught it), so everything including the generated headers
# is compiled without that assumption.
target_compile_options(cheetah_bridge PUBLIC -fno-strict-aliasing)
target_compile_options(cheetah_bridge PRIVATE -Wall -Wextra -Wpedantic -Werror)

foreach(tool mux_replay fake_robot bridge_limits)
  add_executable(${tool} tools/${tool}.cpp)
  target_link_libraries(${tool} PRIVATE cheetah_bridge)
  target_compile_options(${tool} PRIVATE -Wall -Wextra -Wpedantic -Werror)
endforeach()

enable_testing()
foreach(test test_bridge test_watchdog)
  add_executable(${test} tests/${test}.cpp)
  target_link_libraries(${test} PRIVATE cheetah_bridge)
  target_compile_options(${test} PRIVATE -Wall -Wextra -Wpedantic -Werror)
endforeach()
add_test(NAME bridge_unit COMMAND test_bridge)
add_test(NAME bridge_watchdog COMMAND test_watchdog)
