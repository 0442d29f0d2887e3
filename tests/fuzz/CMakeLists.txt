# libFuzzer harnesses (clang only), built on their own: tests/fuzz/run.sh configures this
# directory with clang into build-fuzz/ and runs each harness for a bounded time.
#   fuzz_manifest  the manifest parser and planner (engine/src/plan.cpp)
#   fuzz_csv       the plate-curve CSV import (calibrate/src/fit/csv_import.cpp)
# Both with AddressSanitizer and UndefinedBehaviorSanitizer; any report aborts.
cmake_minimum_required(VERSION 3.20)
project(mpdem_fuzz LANGUAGES C CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "the fuzz harnesses need clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
endif()
find_package(nlohmann_json REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C CXX)

set(ROOT ${CMAKE_CURRENT_SOURCE_DIR}/../..)
set(SANITIZE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)

add_executable(fuzz_manifest fuzz_manifest.cpp
  ${ROOT}/engine/src/plan.cpp ${ROOT}/engine/src/canonical_json.cpp ${ROOT}/engine/src/registry.cpp)
add_executable(fuzz_csv fuzz_csv.cpp
  ${ROOT}/calibrate/src/fit/csv_import.cpp ${ROOT}/calibrate/src/plate_curves.cpp
  ${ROOT}/engine/src/artifact.cpp ${ROOT}/engine/src/canonical_json.cpp)
foreach(t fuzz_manifest fuzz_csv)
  target_include_directories(${t} PRIVATE ${ROOT}/engine/include ${ROOT}/engine/src ${ROOT}/calibrate/include)
  target_compile_options(${t} PRIVATE ${SANITIZE} -g -O1)
  target_link_options(${t} PRIVATE ${SANITIZE})
  target_link_libraries(${t} PRIVATE nlohmann_json::nlohmann_json OpenSSL::Crypto hdf5::hdf5_cpp hdf5::hdf5)
endforeach()
