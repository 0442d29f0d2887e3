# mpdem::validate - DEM die compaction with the multipoint law, comparison with MCC data,
# reports.
file(GLOB_RECURSE VALIDATE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(mpdem_validate ${VALIDATE_SOURCES})
add_library(mpdem::validate ALIAS mpdem_validate)
target_include_directories(mpdem_validate PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                          PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(mpdem_validate
  PUBLIC mpdem::calibrate mpdem::engine Eigen3::Eigen OpenMP::OpenMP_CXX
  PRIVATE CLI11::CLI11 mpdem_warnings)
# The pair kernel is vectorised (AVX-512 / AVX2 / baseline clones) and must give the same bits
# in every clone: no FMA contraction; no errno or trap semantics on sqrt/div, which only block
# vectorisation (the IEEE results do not change).
set_property(SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/src/dem/pair_forces.cpp
                    ${CMAKE_CURRENT_SOURCE_DIR}/src/dem/grain_law.cpp
                    ${CMAKE_CURRENT_SOURCE_DIR}/src/dem/wall_forces.cpp
                    ${CMAKE_CURRENT_SOURCE_DIR}/src/dem/grain_update.cpp
                    ${CMAKE_CURRENT_SOURCE_DIR}/src/dem/vector_pow.cpp APPEND PROPERTY
             COMPILE_OPTIONS -ffp-contract=off -fno-math-errno -fno-trapping-math)
