# Warnings through one INTERFACE target (Taskflow's tf::default_settings): linked privately by
# our own targets, never imposed on users. -Werror only when MPDEM_WERROR is on (CI).
add_library(mpdem_warnings INTERFACE)
target_compile_options(mpdem_warnings INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wpedantic -Wno-unused-parameter>
  $<$<AND:$<COMPILE_LANGUAGE:CXX>,$<BOOL:${MPDEM_WERROR}>>:-Werror>)
