# Engine unit tests: canonical JSON (RFC 8785 vectors), golden task keys, manifest errors and
# expansion, artifacts, the cache and random DAGs scheduled at several -j. They use the
# engine's internal headers (engine/src).
add_executable(engine_unit_tests
  canonical_json_test.cpp artifact_test.cpp manifest_test.cpp keys_test.cpp scheduler_test.cpp
  test_stages.cpp)
target_include_directories(engine_unit_tests PRIVATE ${MPDEM_SOURCE_DIR}/engine/src)
target_link_libraries(engine_unit_tests PRIVATE mpdem::engine SQLite::SQLite3 GTest::gtest_main mpdem_warnings)
gtest_discover_tests(engine_unit_tests DISCOVERY_TIMEOUT 30)
