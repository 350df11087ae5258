# The `tgpt` Python module (pybind11). Built into build/python, so
#   PYTHONPATH=build/python python3 -c "import tgpt"
# works from the build tree; `cmake --install` puts it under the install
# prefix in the interpreter's platform folder (Debian: with the default
# prefix /usr/local, /usr/local/lib/python3.11/dist-packages, on sys.path).
pybind11_add_module(tgpt_python tgpt_module.cpp)
set_target_properties(tgpt_python PROPERTIES
  OUTPUT_NAME tgpt
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
target_link_libraries(tgpt_python PRIVATE tgpt_io tgpt_reconstruct tgpt_metrics)
target_include_directories(tgpt_python PRIVATE ${PROJECT_SOURCE_DIR})

execute_process(
  COMMAND ${PYTHON_EXECUTABLE} -c "import sysconfig; p = sysconfig.get_path('platlib', vars={'platbase': '', 'base': ''}).lstrip('/'); print(p[6:] if p.startswith('local/') else p)"
  OUTPUT_VARIABLE TGPT_PYTHON_SITE OUTPUT_STRIP_TRAILING_WHITESPACE)
install(TARGETS tgpt_python LIBRARY DESTINATION ${TGPT_PYTHON_SITE} COMPONENT python)

if(TGPT_BUILD_TESTS)
  # pytest from Debian's python3-pytest, on the module in the build tree.
  add_test(NAME python_tests
    COMMAND ${PYTHON_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests
    WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  set_tests_properties(python_tests PROPERTIES
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;TGPT_BINARY=$<TARGET_FILE:tgpt>;TGPT_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
    TIMEOUT 600)
endif()
