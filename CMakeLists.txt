cmake_minimum_required(VERSION 3.20)
project(ironcal VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 CONFIG QUIET)

# Core: header-only, no heap, no exceptions, no I/O.
add_library(ironcal_core INTERFACE)
target_include_directories(ironcal_core INTERFACE ${CMAKE_SOURCE_DIR}/include)
target_link_libraries(ironcal_core INTERFACE Eigen3::Eigen)

# Application layer: I/O, pipeline, simulator, evaluation, HTML report.
# src/ and its folders by concern (io/, pipeline/, sim/, report/).
file(GLOB_RECURSE IRONCAL_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/src/*.cpp)
add_library(ironcal_app STATIC ${IRONCAL_APP_SOURCES})
target_include_directories(ironcal_app PUBLIC ${CMAKE_SOURCE_DIR}/src /usr/include)
find_package(Threads REQUIRED)
target_link_libraries(ironcal_app PUBLIC ironcal_core nlohmann_json::nlohmann_json Threads::Threads)
# Core templates compiled once in the library rather than in each source (ironcal/ellipsoid_fit.hpp).
target_compile_definitions(ironcal_app PUBLIC IRONCAL_CORE_INSTANCES)
target_compile_options(ironcal_app PRIVATE -Wall -Wextra)
# Eight sources to a translation unit: they include the same headers (Eigen, nlohmann/json),
# parsed once per unit (docs/performance.md, "Build time"). The core's explicit
# instances stay one to a unit: each is among the longest compiles, and two cores share them out.
# -DIRONCAL_UNITY=OFF compiles every source on its own, for the quickest rebuild after an edit.
option(IRONCAL_UNITY "compile the library, the CLI and the tests several sources to a translation unit" ON)
set_target_properties(ironcal_app PROPERTIES UNITY_BUILD ${IRONCAL_UNITY} UNITY_BUILD_BATCH_SIZE 8)
# g++ warns when a type of a source's anonymous namespace is a member of a class it defines for a
# header (LogCsvLines::Impl), once the source is included into a unit rather than being it: harmless.
target_compile_options(ironcal_app PRIVATE $<$<CXX_COMPILER_ID:GNU>:-Wno-subobject-linkage>)
file(GLOB IRONCAL_APP_INSTANCE_SOURCES ${CMAKE_SOURCE_DIR}/src/pipeline/*_instances_*.cpp)
set_source_files_properties(${IRONCAL_APP_INSTANCE_SOURCES} PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
# The HTML report's chart library (uPlot, vendored: third_party/uplot/README.md) and page script,
# compiled into the binary as byte arrays: the page needs nothing beside it and fetches nothing.
set(IRONCAL_REPORT_ASSET_NAMES kUplotJs kUplotCss kPageJs kPageCss)
set(IRONCAL_REPORT_ASSETS ${CMAKE_SOURCE_DIR}/third_party/uplot/uPlot.iife.min.js ${CMAKE_SOURCE_DIR}/third_party/uplot/uPlot.min.css
    ${CMAKE_SOURCE_DIR}/src/report/report_page.js ${CMAKE_SOURCE_DIR}/src/report/report_page.css)
add_custom_command(OUTPUT ${CMAKE_BINARY_DIR}/generated/report_assets.hpp
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${CMAKE_BINARY_DIR}/generated/report_assets.hpp "-DNAMES=${IRONCAL_REPORT_ASSET_NAMES}"
          "-DFILES=${IRONCAL_REPORT_ASSETS}" -P ${CMAKE_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${IRONCAL_REPORT_ASSETS} ${CMAKE_SOURCE_DIR}/cmake/embed_files.cmake VERBATIM)
target_sources(ironcal_app PRIVATE ${CMAKE_BINARY_DIR}/generated/report_assets.hpp)
target_include_directories(ironcal_app PRIVATE ${CMAKE_BINARY_DIR}/generated)

# Python: the interpreter the Debian packages of the Makefile's DEB_PACKAGES (numpy, pytest,
# pybind11) install into, when it has numpy, rather than whichever python3 is first on PATH (a
# pyenv or venv one without them); -DPython3_EXECUTABLE=... chooses another.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  execute_process(COMMAND /usr/bin/python3 -c "import numpy" RESULT_VARIABLE IRONCAL_SYSTEM_NUMPY OUTPUT_QUIET ERROR_QUIET)
  if(IRONCAL_SYSTEM_NUMPY EQUAL 0)
    set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter (tests, Python module)")
  endif()
endif()
find_package(Python3 COMPONENTS Interpreter OPTIONAL_COMPONENTS Development.Module QUIET)
if(Python3_Development.Module_FOUND)
  find_package(pybind11 CONFIG QUIET)
endif()
# The Python module `ironcal` (python/, docs/python.md): on by default where pybind11 is found.
option(IRONCAL_PYTHON "build the Python module ironcal (needs pybind11)" ${pybind11_FOUND})
if(IRONCAL_PYTHON)
  if(NOT pybind11_FOUND)
    message(FATAL_ERROR "IRONCAL_PYTHON: pybind11 not found (Debian: pybind11-dev, python3-dev)")
  endif()
  # Linked into a shared module. No semantic interposition keeps the inlining of the non-PIC build.
  set_target_properties(ironcal_app PROPERTIES POSITION_INDEPENDENT_CODE ON)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_options(ironcal_app PRIVATE -fno-semantic-interposition)
  endif()
endif()

# The CLI's sources five to a translation unit: each of them otherwise compiles CLI11's inline
# functions again.
file(GLOB IRONCAL_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/app/*.cpp)
add_executable(ironcal ${IRONCAL_CLI_SOURCES})
target_link_libraries(ironcal PRIVATE ironcal_app)
# CLI11 is header-only and every subcommand's source includes it: parsed once.
target_precompile_headers(ironcal PRIVATE <CLI/CLI.hpp>)
set_target_properties(ironcal PROPERTIES UNITY_BUILD ${IRONCAL_UNITY} UNITY_BUILD_BATCH_SIZE 5)
target_compile_options(ironcal PRIVATE -Wall -Wextra)

enable_testing()
find_package(GTest REQUIRED)
file(GLOB IRONCAL_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/*.cpp)
add_executable(ironcal_tests ${IRONCAL_TEST_SOURCES})
target_precompile_headers(ironcal_tests PRIVATE <gtest/gtest.h> <Eigen/Dense>)
# The tests are compiled one source to a unit: each defines its own fixtures and helpers in an
# anonymous namespace, and any new test file reshuffles the units so that two of them collide.
set_target_properties(ironcal_tests PROPERTIES UNITY_BUILD OFF)
# g++ warns when a fixture of a test's anonymous namespace is the base of a test defined in a file
# other than the unit's own, as every source of a unity unit is: harmless here.
target_compile_options(ironcal_tests PRIVATE $<$<CXX_COMPILER_ID:GNU>:-Wno-subobject-linkage>)
target_link_libraries(ironcal_tests PRIVATE ironcal_app GTest::gtest GTest::gtest_main)
target_compile_definitions(ironcal_tests PRIVATE
  IRONCAL_SOURCE_DIR="${CMAKE_SOURCE_DIR}" IRONCAL_CLI="$<TARGET_FILE:ironcal>")
add_dependencies(ironcal_tests ironcal)
include(GoogleTest)
gtest_discover_tests(ironcal_tests DISCOVERY_TIMEOUT 60)

# Tests only meaningful on logs of ../shared/data that may not be shipped (tests/shared/,
# tests/data/README.md): registered, as one ctest test with the label `shared`, only where that
# folder exists when CMake runs and IRONCAL_NO_SHARED_TESTS is not set (a build of selected targets,
# as make test-sanitize's, sets it). Not part of `all`: `make check-shared` builds and runs them;
# `make test` neither builds them nor runs the label.
if(EXISTS ${CMAKE_SOURCE_DIR}/../shared/data AND NOT IRONCAL_NO_SHARED_TESTS)
  file(GLOB IRONCAL_SHARED_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/shared/*.cpp)
  add_executable(ironcal_shared_tests EXCLUDE_FROM_ALL ${IRONCAL_SHARED_TEST_SOURCES})
  target_link_libraries(ironcal_shared_tests PRIVATE ironcal_app GTest::gtest GTest::gtest_main)
  target_compile_definitions(ironcal_shared_tests PRIVATE
    IRONCAL_SOURCE_DIR="${CMAKE_SOURCE_DIR}" IRONCAL_CLI="$<TARGET_FILE:ironcal>")
  add_dependencies(ironcal_shared_tests ironcal)
  add_test(NAME SharedLogs COMMAND ironcal_shared_tests)
  set_tests_properties(SharedLogs PROPERTIES LABELS shared)
endif()

if(IRONCAL_PYTHON)
  # NO_EXTRAS: no LTO (one file over a static library gains nothing from it but link time), no strip.
  pybind11_add_module(ironcal_python NO_EXTRAS ${CMAKE_SOURCE_DIR}/python/ironcal_module.cpp)
  set_target_properties(ironcal_python PROPERTIES OUTPUT_NAME ironcal LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
  target_include_directories(ironcal_python PRIVATE ${CMAKE_SOURCE_DIR}/app)
  target_link_libraries(ironcal_python PRIVATE ironcal_app)
  target_compile_options(ironcal_python PRIVATE -Wall -Wextra)
  # python/tests/ against this build's module and CLI (python/tests/conftest.py finds both).
  execute_process(COMMAND ${Python3_EXECUTABLE} -c "import numpy, pytest" RESULT_VARIABLE IRONCAL_PYTEST_MISSING
                  OUTPUT_QUIET ERROR_QUIET)
  if(IRONCAL_PYTEST_MISSING EQUAL 0)
    add_test(NAME PythonModule
             COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${CMAKE_BINARY_DIR} IRONCAL_CLI=$<TARGET_FILE:ironcal>
                     ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_SOURCE_DIR}/python/tests
             WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  else()
    message(WARNING "${Python3_EXECUTABLE} lacks numpy or pytest: the Python module's tests are not run (make setup)")
  endif()
endif()
# The compiled-in WMM coefficients are what tools/wmm_cof_to_inc.py makes of the shipped file.
find_package(Python3 COMPONENTS Interpreter QUIET)  # found above, with the Python module's components
if(Python3_Interpreter_FOUND)
  add_test(NAME WmmCoefficientsIncUpToDate
           COMMAND ${Python3_EXECUTABLE} tools/wmm_cof_to_inc.py data/wmm/WMM2025.COF
                   --check src/pipeline/wmm2025_coefficients.inc
           WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
endif()
# The HTML report in headless Chromium, offline (tests/report_browser_test.py): fails, saying
# `make setup` installs it, where chromium-headless-shell is missing. The real log's page is
# screenshotted into the build directory (`make report-figure` copies it to docs/figures/).
if(Python3_Interpreter_FOUND)
  foreach(case real sim compare refused)
    set(shot "")
    if(case STREQUAL "real")
      set(shot --screenshot ${CMAKE_BINARY_DIR}/report.png)
    endif()
    add_test(NAME ReportBrowser.${case}
             COMMAND ${Python3_EXECUTABLE} ${CMAKE_SOURCE_DIR}/tests/report_browser_test.py --ironcal $<TARGET_FILE:ironcal>
                     --source ${CMAKE_SOURCE_DIR} --work ${CMAKE_BINARY_DIR}/report_browser_${case} --case ${case} ${shot})
    set_tests_properties(ReportBrowser.${case} PROPERTIES TIMEOUT 180)
  endforeach()
endif()

# Own executable: it replaces the global allocator with a counting one (tests/noheap/).
add_executable(ironcal_noheap_tests ${CMAKE_SOURCE_DIR}/tests/noheap/test_no_heap.cpp)
target_link_libraries(ironcal_noheap_tests PRIVATE ironcal_app GTest::gtest GTest::gtest_main)
target_compile_options(ironcal_noheap_tests PRIVATE -Wall -Wextra)
gtest_discover_tests(ironcal_noheap_tests DISCOVERY_TIMEOUT 60)

# The float core as firmware would build it: no exceptions, no RTTI, Eigen forbidden to malloc.
# Not part of `all` (the test below runs the same program with asserts on): built for the size and
# instruction counts of examples/embedded/README.md (`cmake --build build --target ironcal-embedded-example`).
add_executable(ironcal-embedded-example EXCLUDE_FROM_ALL ${CMAKE_SOURCE_DIR}/examples/embedded/main.cpp)
target_link_libraries(ironcal-embedded-example PRIVATE ironcal_core)
target_compile_options(ironcal-embedded-example PRIVATE -fno-exceptions -fno-rtti -Wall -Wextra)
target_compile_definitions(ironcal-embedded-example PRIVATE EIGEN_NO_MALLOC EIGEN_NO_DEBUG)
# Same with asserts on: EIGEN_NO_DEBUG also silences EIGEN_NO_MALLOC's assertion.
add_executable(ironcal-embedded-example-check ${CMAKE_SOURCE_DIR}/examples/embedded/main.cpp)
target_link_libraries(ironcal-embedded-example-check PRIVATE ironcal_core)
target_compile_options(ironcal-embedded-example-check PRIVATE -fno-exceptions -fno-rtti -UNDEBUG -Wall -Wextra)
target_compile_definitions(ironcal-embedded-example-check PRIVATE EIGEN_NO_MALLOC)
add_test(NAME EmbeddedExampleNoMallocAsserts COMMAND ironcal-embedded-example-check)

# The libFuzzer harnesses (fuzz/, built with their sanitizers by `make fuzz`) compiled as plain
# objects in `all`, so that a change of the library's API breaks the build rather than `make fuzz`.
file(GLOB IRONCAL_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/fuzz/*.cpp)
add_library(ironcal_fuzz_harnesses OBJECT ${IRONCAL_FUZZ_SOURCES})
target_include_directories(ironcal_fuzz_harnesses PRIVATE ${CMAKE_SOURCE_DIR}/fuzz)
target_link_libraries(ironcal_fuzz_harnesses PRIVATE ironcal_app)
target_compile_options(ironcal_fuzz_harnesses PRIVATE -Wall -Wextra)

find_package(benchmark QUIET)
file(GLOB IRONCAL_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/bench/*.cpp)
if(benchmark_FOUND AND IRONCAL_BENCH_SOURCES)
  # Not part of `all`: `make bench` builds it, so `make test` does not pay for it.
  add_executable(ironcal-bench EXCLUDE_FROM_ALL ${IRONCAL_BENCH_SOURCES})
  target_link_libraries(ironcal-bench PRIVATE ironcal_app benchmark::benchmark)
endif()
