# Engine unit tests: canonical JSON (RFC 8785 vectors), golden task keys, manifest errors and
# expansion, artifacts, the cache and random DAGs scheduled at several -j. They use the
# engine's internal headers (engine/src).
add_executable(engine_unit_tests
  test_canonical_json.cpp test_artifact.cpp test_manifest.cpp test_keys.cpp test_scheduler.cpp
  test_eta.cpp test_param_table.cpp test_stages.cpp test_subpipelines.cpp)
target_include_directories(engine_unit_tests PRIVATE ${MPDEM_SOURCE_DIR}/engine/src)
target_link_libraries(engine_unit_tests PRIVATE mpdem::engine SQLite::SQLite3 GTest::gtest_main mpdem_warnings)
gtest_discover_tests(engine_unit_tests DISCOVERY_TIMEOUT 30)
# GCC 12 gives a false -Wrestrict inside libstdc++'s string assignment at -O2 for this file
# (GCC bug 105329: it names no line of ours); off for this one file only.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  set_source_files_properties(test_stages.cpp PROPERTIES COMPILE_OPTIONS -Wno-restrict)
endif()
