# Tests of the DEM die compaction and the comparison with reference data (docs/design.md §6).
add_executable(validate_dem_tests
  test_dem_kernel.cpp
  test_dem_physics.cpp
  test_compaction.cpp
  test_compare.cpp)
target_link_libraries(validate_dem_tests PRIVATE mpdem::validate GTest::gtest_main)
target_compile_definitions(validate_dem_tests PRIVATE MPDEM_SOURCE_DIR="${MPDEM_SOURCE_DIR}")
# The vectorised pair kernel's private header (its variants are tested directly).
target_include_directories(validate_dem_tests PRIVATE ${MPDEM_SOURCE_DIR}/validate/src ${MPDEM_SOURCE_DIR}/engine/src)
# Tests that run two threads (named *Threads*, see tests/CMakeLists.txt) count as two processors,
# so that `ctest -j 2` runs nothing beside them.
gtest_discover_tests(validate_dem_tests
  TEST_FILTER "-*Slow*:*Threads*"
  PROPERTIES TIMEOUT 300
  DISCOVERY_TIMEOUT 60)
gtest_discover_tests(validate_dem_tests
  TEST_FILTER "*Threads*-*Slow*"
  PROPERTIES TIMEOUT 300 PROCESSORS 2
  DISCOVERY_TIMEOUT 60)
# The full-size default compaction (2000 grains to 250 MPa and back): minutes.
add_test(NAME validate_dem.SlowDefaultCompaction
         COMMAND validate_dem_tests --gtest_filter=*Slow*)
set_tests_properties(validate_dem.SlowDefaultCompaction PROPERTIES LABELS slow TIMEOUT 1800 PROCESSORS 2)

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/report/CMakeLists.txt)
  add_subdirectory(report)
endif()
