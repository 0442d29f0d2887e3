add_subdirectory(pd)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/fit/CMakeLists.txt)
  add_subdirectory(fit)
endif()
