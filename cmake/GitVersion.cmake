# The code version recorded in every artifact's provenance: `git describe` at build time.
# A custom target regenerates version.cpp on every build, rewriting it only when it changes.
set(MPDEM_VERSION_CPP ${CMAKE_BINARY_DIR}/generated/mpdem_version.cpp)
add_custom_target(mpdem_version_gen
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_SOURCE_DIR} -DOUTPUT=${MPDEM_VERSION_CPP}
          -DFALLBACK=${PROJECT_VERSION} -P ${CMAKE_SOURCE_DIR}/cmake/WriteVersion.cmake
  BYPRODUCTS ${MPDEM_VERSION_CPP}
  COMMENT "mpdem code version")
