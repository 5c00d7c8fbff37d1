# The PyPI ROS wheels export *__rosidl_generator_py targets whose include folders
# name the machine that built the wheels (/opt/python/...). CMake refuses imported
# targets with missing include folders, so drop those entries. A regular ROS 2
# install has no such entries and is left untouched. Included after find_package.
get_property(_ldog_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _ldog_imported)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_dirs)
    list(FILTER _dirs EXCLUDE REGEX "^/opt/python/")
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_dirs}")
  endif()
endforeach()
