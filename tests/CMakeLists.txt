# Test suite. Label "slow" marks large physics runs: `make test` runs everything else,
# `make test-slow` runs them too. Every test is registered with gtest_discover_tests or
# add_test, so ctest is the one runner.
find_package(GTest REQUIRED)
include(GoogleTest)
set(MPDEM_EXE $<TARGET_FILE:mpdem>)
set(MPDEM_SOURCE_DIR ${CMAKE_SOURCE_DIR})
foreach(dir engine calibrate validate cli engine_mpi reproduce readme)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
