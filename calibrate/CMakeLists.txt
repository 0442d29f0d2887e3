# mpdem::calibrate - the multipoint law (header-only, shared with validate/), the
# peridynamic single grain (pd.plate_confinement), curve import and the Ceres/NLopt fit.
file(GLOB_RECURSE CALIBRATE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(mpdem_calibrate ${CALIBRATE_SOURCES})
add_library(mpdem::calibrate ALIAS mpdem_calibrate)
target_include_directories(mpdem_calibrate PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                           PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(mpdem_calibrate
  PUBLIC mpdem::engine Eigen3::Eigen OpenMP::OpenMP_CXX
  PRIVATE Ceres::ceres NLopt::nlopt CLI11::CLI11 mpdem_warnings)
