cmake_minimum_required(VERSION 3.22)
project(tiltdem VERSION 0.1.0 LANGUAGES CXX C)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TILTDEM_WERROR "Treat warnings as errors" OFF)
option(TILTDEM_OPENMP "Use OpenMP threads" ON)
option(TILTDEM_NATIVE "Tune for this CPU (-march=native)" OFF)
set(TILTDEM_SANITIZE "none" CACHE STRING "Sanitizers: none | address,undefined")
set(TILTDEM_TEST_LABEL_SLOW "slow" CACHE STRING "ctest label of slow validation tests")

find_package(fmt REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(GTest REQUIRED)
find_package(benchmark QUIET)
if(TILTDEM_OPENMP)
  find_package(OpenMP REQUIRED COMPONENTS CXX)
endif()

add_library(tiltdem_warnings INTERFACE)
target_compile_options(tiltdem_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow=local)
add_compile_options(-ffp-contract=off)
if(TILTDEM_WERROR)
  target_compile_options(tiltdem_warnings INTERFACE -Werror)
endif()
if(NOT TILTDEM_SANITIZE STREQUAL "none")
  add_compile_options(-fsanitize=${TILTDEM_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${TILTDEM_SANITIZE})
  add_compile_definitions(TILTDEM_SANITIZED)
  # GCC 12 reports false -Wmaybe-uninitialized inside libstdc++ (std::regex, std::function)
  # when instrumenting; the Release build keeps the warning as an error.
  add_compile_options(-Wno-maybe-uninitialized)
endif()
if(TILTDEM_NATIVE)
  add_compile_options(-march=native)
endif()

# The library: every source under src/ except the command-line front end.
file(GLOB_RECURSE TILTDEM_LIB_SOURCES CONFIGURE_DEPENDS src/*.cpp)
list(FILTER TILTDEM_LIB_SOURCES EXCLUDE REGEX ".*/src/cli/.*")
# SIMD pair-law kernels: lane-wise sqrt must compile to one vector instruction (it is correctly
# rounded either way); vector types only cross always-inline helpers; the pre-allocation
# scheduling pass interleaves the kernel's unrolled groups (reordering only: the same values;
# docs/performance.md). On x86-64 (unless -march=native) the 8- and 4-lane kernels are files of
# their own, each compiled whole for its instruction set, and batch_laws.cpp picks one at run
# time (contact/batch_kernel_impl.hpp).
set(TILTDEM_KERNEL_OPTIONS "-fno-math-errno;-Wno-psabi;-fschedule-insns;-fsched-pressure")
set_source_files_properties(src/contact/batch_laws.cpp PROPERTIES
                            COMPILE_OPTIONS "${TILTDEM_KERNEL_OPTIONS}")
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$" AND NOT TILTDEM_NATIVE)
  set_source_files_properties(src/contact/batch_laws_avx512.cpp PROPERTIES
                              COMPILE_OPTIONS "${TILTDEM_KERNEL_OPTIONS};-march=x86-64-v4")
  set_source_files_properties(src/contact/batch_laws_avx2.cpp PROPERTIES
                              COMPILE_OPTIONS "${TILTDEM_KERNEL_OPTIONS};-march=x86-64-v3")
  set_source_files_properties(src/contact/batch_laws.cpp PROPERTIES
                              COMPILE_DEFINITIONS TILTDEM_KERNEL_ISA_FILES)
else()
  list(FILTER TILTDEM_LIB_SOURCES EXCLUDE REGEX ".*/src/contact/batch_laws_avx(2|512)\\.cpp$")
endif()
add_library(tiltdem_lib STATIC ${TILTDEM_LIB_SOURCES})
target_include_directories(tiltdem_lib PUBLIC src ${HDF5_INCLUDE_DIRS})
target_link_libraries(tiltdem_lib PUBLIC fmt::fmt tomlplusplus::tomlplusplus nlohmann_json::nlohmann_json ${HDF5_C_LIBRARIES}
                      PRIVATE tiltdem_warnings)
target_compile_definitions(tiltdem_lib PUBLIC TILTDEM_VERSION="${PROJECT_VERSION}"
                           TILTDEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           TILTDEM_BUILD_FLAGS="${CMAKE_BUILD_TYPE} ${CMAKE_CXX_FLAGS} sanitize=${TILTDEM_SANITIZE}")
if(TILTDEM_OPENMP)
  target_link_libraries(tiltdem_lib PUBLIC OpenMP::OpenMP_CXX)
endif()

# Presets are embedded in the executable so `tiltdem run` needs no files.
file(GLOB TILTDEM_PRESETS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/presets/*.toml)
set(TILTDEM_PRESETS_CPP ${PROJECT_BINARY_DIR}/generated/presets_embedded.cpp)
add_custom_command(
  OUTPUT ${TILTDEM_PRESETS_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${TILTDEM_PRESETS_CPP} -DDIR=${PROJECT_SOURCE_DIR}/presets
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_presets.cmake
  DEPENDS ${TILTDEM_PRESETS} ${PROJECT_SOURCE_DIR}/cmake/embed_presets.cmake
  COMMENT "Embedding presets")
add_library(tiltdem_presets STATIC ${TILTDEM_PRESETS_CPP})
target_include_directories(tiltdem_presets PUBLIC src)
target_link_libraries(tiltdem_lib PUBLIC tiltdem_presets)

file(GLOB_RECURSE TILTDEM_CLI_SOURCES CONFIGURE_DEPENDS src/cli/*.cpp)
add_executable(tiltdem ${TILTDEM_CLI_SOURCES})
target_link_libraries(tiltdem PRIVATE tiltdem_lib CLI11::CLI11 tiltdem_warnings)

# Tests: one executable per file, registered by file name (tests/<tier>/<name>.cpp -> <tier>_<name>).
enable_testing()
include(GoogleTest)
file(GLOB_RECURSE TILTDEM_TEST_SOURCES CONFIGURE_DEPENDS tests/*.cpp)
list(FILTER TILTDEM_TEST_SOURCES EXCLUDE REGEX ".*/tests/support/.*")
file(GLOB TILTDEM_TEST_SUPPORT CONFIGURE_DEPENDS tests/support/*.cpp)
add_library(tiltdem_test_support STATIC ${TILTDEM_TEST_SUPPORT} ${PROJECT_SOURCE_DIR}/cmake/empty.cpp)
target_include_directories(tiltdem_test_support PUBLIC tests)
target_link_libraries(tiltdem_test_support PUBLIC tiltdem_lib GTest::gtest)
# A sanitizer build skips the *_nosan.cpp tests (ctest -LE nosan would not run them anyway):
# they are the slowest files to compile under instrumentation.
if(NOT TILTDEM_SANITIZE STREQUAL "none")
  list(FILTER TILTDEM_TEST_SOURCES EXCLUDE REGEX ".*_nosan\\.cpp$")
endif()
foreach(src ${TILTDEM_TEST_SOURCES})
  get_filename_component(tier ${src} DIRECTORY)
  get_filename_component(tier ${tier} NAME)
  get_filename_component(name ${src} NAME_WE)
  set(target ${tier}_${name})
  add_executable(${target} ${src})
  target_link_libraries(${target} PRIVATE tiltdem_test_support GTest::gtest_main tiltdem_warnings)
  target_compile_definitions(${target} PRIVATE TILTDEM_EXE="$<TARGET_FILE:tiltdem>")
  add_dependencies(${target} tiltdem)
  gtest_discover_tests(${target} TEST_PREFIX "${tier}." PROPERTIES LABELS ${tier}
                       DISCOVERY_TIMEOUT 60)
  # Files named *_nosan.cpp hold tests too slow for the sanitizer stage of scripts/test.sh
  # (ctest -LE nosan): their tests get the labels "<tier>;nosan". (A list does not survive
  # gtest_discover_tests' PROPERTIES, so the labels are set by a ctest include file that runs
  # after the discovered tests are defined; ${target}_TESTS is the list they define.)
  if(name MATCHES "_nosan$")
    set(label_file ${PROJECT_BINARY_DIR}/${target}_labels.cmake)
    file(WRITE ${label_file}
         "if(DEFINED ${target}_TESTS)\n"
         "  set_tests_properties(\${${target}_TESTS} PROPERTIES LABELS \"${tier};nosan\")\n"
         "endif()\n")
    set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${label_file})
  endif()
endforeach()

if(benchmark_FOUND AND TILTDEM_SANITIZE STREQUAL "none")
  file(GLOB TILTDEM_BENCH_SOURCES CONFIGURE_DEPENDS bench/*.cpp)
  foreach(src ${TILTDEM_BENCH_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(bench_${name} ${src})
    target_link_libraries(bench_${name} PRIVATE tiltdem_lib benchmark::benchmark)
  endforeach()
endif()
