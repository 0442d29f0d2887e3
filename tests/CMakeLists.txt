# Test suite. Label "slow" marks large physics runs: `make test` runs everything else,
# `make test-slow` runs them too. Every test is registered with gtest_discover_tests or
# add_test, so ctest is the one runner.
#
# A test that keeps two cores busy (two OpenMP threads, two MPI ranks, two tasks at once) has
# PROCESSORS 2 (gtest tests: "Threads" in the name, discovered separately), so that
# `ctest -j $(nproc)` never runs more busy threads than cores. libgomp's threads spin at every
# barrier before they sleep: three such DEM tests side by side on two cores took 20-24 s each
# here (0.7-2.3 s alone), and on a busy CI host two of them passed 300 s.
find_package(GTest REQUIRED)
include(GoogleTest)
set(MPDEM_EXE $<TARGET_FILE:mpdem>)
set(MPDEM_SOURCE_DIR ${CMAKE_SOURCE_DIR})
foreach(dir engine calibrate validate cli bad_input engine_mpi reproduce readme reference)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
