add_subdirectory(pd)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/fit/CMakeLists.txt)
  add_subdirectory(fit)
endif()
# Closed forms of the PD model's fracture and plasticity (critical stretch, residual plastic
# strain of a uniaxial cycle) on cubic blocks; their helpers are tests/calibrate/pd/lps_block.h.
add_executable(test_pd_physics pd/test_fracture.cpp pd/test_plastic_cycle.cpp)
target_link_libraries(test_pd_physics PRIVATE mpdem::calibrate GTest::gtest_main mpdem_warnings)
gtest_discover_tests(test_pd_physics TEST_PREFIX "pd." DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "pd")
