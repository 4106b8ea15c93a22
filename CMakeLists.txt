# shearstudy: parameter studies of sheared granular flow with DEM.
# sim/ is the serial DEM kernel, engine/ the study engine and CLI, tests/ GoogleTest, bench/ Google Benchmark.
cmake_minimum_required(VERSION 3.22)
project(shearstudy VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

# The contact loop is vectorised. Target the highest x86-64 level this machine runs: x86-64-v4 (AVX-512: eight
# contacts at a time; bench/README.md, item 6) or else x86-64-v3 (AVX2, FMA; every x86-64 server since about
# 2015). Never -march=native: a run's bits then depend only on its parameters and this one setting, which a
# study resumed elsewhere must share (docs/reliability.md, "Bitwise determinism").
set(SHEARSTUDY_ARCH "auto" CACHE STRING "Target ISA for -march: auto, none, or a -march value such as x86-64-v3")
if(SHEARSTUDY_ARCH STREQUAL "auto")
  set(SHEARSTUDY_ARCH "none")
  if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
    include(CheckCXXSourceRuns)
    set(CMAKE_REQUIRED_FLAGS "-march=x86-64-v3")
    check_cxx_source_runs("int main() { __builtin_cpu_init(); return __builtin_cpu_supports(\"avx2\") && __builtin_cpu_supports(\"fma\") ? 0 : 1; }"
                          SHEARSTUDY_HOST_HAS_X86_64_V3)
    set(CMAKE_REQUIRED_FLAGS "-march=x86-64-v4")
    check_cxx_source_runs("int main() { __builtin_cpu_init(); return __builtin_cpu_supports(\"avx512f\") && __builtin_cpu_supports(\"avx512bw\") && __builtin_cpu_supports(\"avx512dq\") && __builtin_cpu_supports(\"avx512vl\") && __builtin_cpu_supports(\"avx512cd\") ? 0 : 1; }"
                          SHEARSTUDY_HOST_HAS_X86_64_V4)
    unset(CMAKE_REQUIRED_FLAGS)
    if(SHEARSTUDY_HOST_HAS_X86_64_V4)
      set(SHEARSTUDY_ARCH "x86-64-v4")
    elseif(SHEARSTUDY_HOST_HAS_X86_64_V3)
      set(SHEARSTUDY_ARCH "x86-64-v3")
    endif()
  endif()
endif()
if(NOT SHEARSTUDY_ARCH STREQUAL "none")
  add_compile_options(-march=${SHEARSTUDY_ARCH})
endif()
message(STATUS "shearstudy: -march=${SHEARSTUDY_ARCH}")

option(SHEARSTUDY_MPI "Build the MPI study driver (needs OpenMPI)" OFF)

find_package(TBB REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(SQLite3 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(fmt REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
# The web status page (engine/web): cpp-httplib for HTTP (Debian's is a compiled library, found by pkg-config) and
# Debian's Chart.js for the plots, served from its installed file, never fetched from the internet.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_file(SHEARSTUDY_CHARTJS chart.min.js PATHS /usr/share/javascript/chart.js NO_DEFAULT_PATH REQUIRED)
# Debian's python3 has the packages tools/setup.sh installs; the first python3 on PATH may be another (pyenv, a
# virtualenv) without them. The tests start the one found here (SHEARSTUDY_PYTHON).
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "python3 for the tests and tools")
endif()
find_package(Python3 COMPONENTS Interpreter)

set(SHEARSTUDY_WARNINGS -Wall -Wextra)

# The serial DEM kernel: knows nothing of TBB, SQLite or JSON.
file(GLOB SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/sim/*.cpp)
add_library(shearstudy_sim STATIC ${SIM_SOURCES})
target_include_directories(shearstudy_sim PUBLIC ${CMAKE_SOURCE_DIR})
# Neither flag changes a result: sqrt without errno and no trapping let the contact loop vectorise.
target_compile_options(shearstudy_sim PRIVATE ${SHEARSTUDY_WARNINGS} -fno-math-errno -fno-trapping-math)
target_link_libraries(shearstudy_sim PUBLIC fmt::fmt)

# The study engine: study files, statistics, results store, scheduling, analysis.
file(GLOB ENGINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/engine/*/*.cpp)
list(REMOVE_ITEM ENGINE_SOURCES ${CMAKE_SOURCE_DIR}/engine/cli/main.cpp)
add_library(shearstudy_engine STATIC ${ENGINE_SOURCES})
target_include_directories(shearstudy_engine PUBLIC ${CMAKE_SOURCE_DIR})
target_compile_definitions(shearstudy_engine PUBLIC
  SHEARSTUDY_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  SHEARSTUDY_VERSION="${PROJECT_VERSION}")
target_link_libraries(shearstudy_engine PUBLIC shearstudy_sim TBB::tbb Eigen3::Eigen SQLite::SQLite3
  nlohmann_json::nlohmann_json fmt::fmt CLI11::CLI11 PkgConfig::HTTPLIB)
target_compile_options(shearstudy_engine PRIVATE ${SHEARSTUDY_WARNINGS})
target_compile_definitions(shearstudy_engine PRIVATE SHEARSTUDY_CHARTJS="${SHEARSTUDY_CHARTJS}")
# The results schema is compiled in (engine/store/store.cpp includes it as a raw string), so that the binary works
# without the source tree; editing schemas/results.sql reconfigures and rebuilds.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/schemas/results.sql)
file(READ ${CMAKE_SOURCE_DIR}/schemas/results.sql SHEARSTUDY_RESULTS_SCHEMA)
file(CONFIGURE OUTPUT ${CMAKE_BINARY_DIR}/generated/results_schema.inc
  CONTENT "R\"schema_sql(@SHEARSTUDY_RESULTS_SCHEMA@)schema_sql\"\n" @ONLY)
target_include_directories(shearstudy_engine PRIVATE ${CMAKE_BINARY_DIR}/generated)
# Provenance (engine/store/provenance.cpp): the source commit, compiler, -march level, version and build type as
# generated/build_provenance.h, written at every build by cmake/provenance.cmake but changed only when a value changed
# (a commit, a first edit after one), so that builds stay incremental.
set(SHEARSTUDY_PROVENANCE_ARGS -DSOURCE_DIR=${CMAKE_SOURCE_DIR} -DOUTPUT=${CMAKE_BINARY_DIR}/generated/build_provenance.h
    -DVERSION=${PROJECT_VERSION} "-DCOMPILER=${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}"
    -DMARCH=${SHEARSTUDY_ARCH} "-DBUILD_TYPE=${CMAKE_BUILD_TYPE}")
execute_process(COMMAND ${CMAKE_COMMAND} ${SHEARSTUDY_PROVENANCE_ARGS} -P ${CMAKE_SOURCE_DIR}/cmake/provenance.cmake)
add_custom_target(shearstudy_provenance
  COMMAND ${CMAKE_COMMAND} ${SHEARSTUDY_PROVENANCE_ARGS} -P ${CMAKE_SOURCE_DIR}/cmake/provenance.cmake
  BYPRODUCTS ${CMAKE_BINARY_DIR}/generated/build_provenance.h
  VERBATIM)
add_dependencies(shearstudy_engine shearstudy_provenance)
# The web page's files (engine/web/assets) are compiled in the same way, as generated/web_assets.inc, an array of
# {name, content type, text} that engine/web/server.cpp serves.
file(GLOB SHEARSTUDY_WEB_ASSETS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/engine/web/assets/*)
set(SHEARSTUDY_WEB_ASSETS_INC "constexpr Asset kAssets[] = {\n")
foreach(asset ${SHEARSTUDY_WEB_ASSETS})
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${asset})
  file(READ ${asset} asset_text)
  get_filename_component(asset_name ${asset} NAME)
  get_filename_component(asset_ext ${asset} LAST_EXT)
  set(asset_type "text/plain")
  if(asset_ext STREQUAL ".html")
    set(asset_type "text/html; charset=utf-8")
  elseif(asset_ext STREQUAL ".js")
    set(asset_type "text/javascript; charset=utf-8")
  elseif(asset_ext STREQUAL ".css")
    set(asset_type "text/css; charset=utf-8")
  endif()
  string(APPEND SHEARSTUDY_WEB_ASSETS_INC "    {\"${asset_name}\", \"${asset_type}\", R\"asset(${asset_text})asset\"},\n")
endforeach()
string(APPEND SHEARSTUDY_WEB_ASSETS_INC "};\n")
file(WRITE ${CMAKE_BINARY_DIR}/generated/web_assets.inc.new "${SHEARSTUDY_WEB_ASSETS_INC}")
configure_file(${CMAKE_BINARY_DIR}/generated/web_assets.inc.new ${CMAKE_BINARY_DIR}/generated/web_assets.inc COPYONLY)

add_executable(shearstudy engine/cli/main.cpp)
target_link_libraries(shearstudy PRIVATE shearstudy_engine)
target_compile_options(shearstudy PRIVATE ${SHEARSTUDY_WARNINGS})
set_target_properties(shearstudy PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

enable_testing()
file(GLOB TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/tests/*.cpp)
add_executable(shearstudy_tests ${TEST_SOURCES})
target_link_libraries(shearstudy_tests PRIVATE shearstudy_engine GTest::gtest GTest::gtest_main)
target_compile_options(shearstudy_tests PRIVATE ${SHEARSTUDY_WARNINGS})
target_compile_definitions(shearstudy_tests PRIVATE
  SHEARSTUDY_BINARY="$<TARGET_FILE:shearstudy>"
  SHEARSTUDY_TEST_DATA="${CMAKE_SOURCE_DIR}/tests")
if(Python3_Interpreter_FOUND)
  target_compile_definitions(shearstudy_tests PRIVATE SHEARSTUDY_PYTHON="${Python3_EXECUTABLE}")
else()
  target_compile_definitions(shearstudy_tests PRIVATE SHEARSTUDY_PYTHON="python3")
endif()
include(GoogleTest)
# Tests labelled "long" (name prefix Long) are left out of the default run; see README.
gtest_discover_tests(shearstudy_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 1200)
# The web status page in headless Chromium (tests/web_browser_test.py; tools/setup.sh installs the browser).
add_test(NAME WebBrowser.PageShowsTheStoredStudyAndFollowsARunningOne
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_SOURCE_DIR}/tests/web_browser_test.py --binary $<TARGET_FILE:shearstudy>)
set_tests_properties(WebBrowser.PageShowsTheStoredStudyAndFollowsARunningOne PROPERTIES LABELS browser TIMEOUT 900)
# C_c of the paper's family from K* subsets agrees (docs/validation.md, "The critical point"): runs a 27-run study.
add_test(NAME LongCritical.KStarSubsetsOfThePaperFamilyAgree
         COMMAND ${CMAKE_SOURCE_DIR}/tests/critical-subsets-test.sh $<TARGET_FILE:shearstudy>)
set_tests_properties(LongCritical.KStarSubsetsOfThePaperFamilyAgree PROPERTIES LABELS long TIMEOUT 7200)

file(GLOB BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/bench/*.cpp)
if(BENCH_SOURCES)
  add_executable(shearstudy_bench ${BENCH_SOURCES})
  target_link_libraries(shearstudy_bench PRIVATE shearstudy_engine benchmark::benchmark)
  target_compile_options(shearstudy_bench PRIVATE ${SHEARSTUDY_WARNINGS})
endif()

# The MPI study driver, only with -DSHEARSTUDY_MPI=ON: engine/run/mpi_*.cpp compile to nothing without
# SHEARSTUDY_WITH_MPI, and tests/test_mpi.cpp launches the built binary with mpiexec.
if(SHEARSTUDY_MPI)
  set(MPI_CXX_SKIP_MPICXX ON)  # the C API only: the deprecated C++ bindings are not used
  find_package(MPI REQUIRED COMPONENTS CXX)
  target_compile_definitions(shearstudy_engine PUBLIC SHEARSTUDY_WITH_MPI)
  target_link_libraries(shearstudy_engine PUBLIC MPI::MPI_CXX)
  target_compile_definitions(shearstudy_tests PRIVATE SHEARSTUDY_MPIEXEC="${MPIEXEC_EXECUTABLE}")
  # A real Slurm on this machine (tests/slurm/slurm-test.sh, tools/slurm/local-cluster.sh) runs studies through
  # tools/slurm/*.sbatch, srun launching this build. Long, and needs root and Debian's Slurm: see README.
  add_test(NAME LongSlurm.StudiesRunStopAndResumeUnderSlurm
           COMMAND bash ${CMAKE_SOURCE_DIR}/tests/slurm/slurm-test.sh $<TARGET_FILE:shearstudy>)
  set_tests_properties(LongSlurm.StudiesRunStopAndResumeUnderSlurm PROPERTIES LABELS "long;slurm" TIMEOUT 3600
                       RUN_SERIAL TRUE)
endif()

# ---------------------------------------------------------------------------------------------------------
# Reliability builds, each in a build directory of its own (docs/reliability.md has the commands and what they
# found). Neither changes a result: they add checks around the same arithmetic.
#
# -DSHEARSTUDY_SANITIZE=ON: AddressSanitizer and UndefinedBehaviorSanitizer on every target, any finding fatal.
# The tests that launch the binary launch the sanitized one (SHEARSTUDY_BINARY names this build's).
# float-cast-overflow (a double too large for its int) is part of clang's "undefined" but not of GCC's.
option(SHEARSTUDY_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SHEARSTUDY_FUZZ "Build the libFuzzer targets in tests/fuzz (clang only)" OFF)
set(SHEARSTUDY_SANITIZER_FLAGS -fsanitize=address,undefined,float-cast-overflow -fno-omit-frame-pointer
                               -fno-sanitize-recover=undefined,float-cast-overflow)
# oneTBB's flow graph (2021.8, its _flow_graph_impl.h) casts each finished task to its type after destroying it,
# which the vptr check reports; the two files that build flow graphs go without that one check.
if(SHEARSTUDY_SANITIZE OR SHEARSTUDY_FUZZ)
  set_source_files_properties(engine/run/flow_graph.cpp engine/run/mpi_transport.cpp PROPERTIES COMPILE_OPTIONS
                              -fno-sanitize=vptr)
endif()
if(SHEARSTUDY_SANITIZE)
  # On the kernel library, PUBLIC: every other target links it, so every object and executable gets the flags.
  target_compile_options(shearstudy_sim PUBLIC ${SHEARSTUDY_SANITIZER_FLAGS})
  target_link_options(shearstudy_sim PUBLIC ${SHEARSTUDY_SANITIZER_FLAGS})
endif()

# -DSHEARSTUDY_FUZZ=ON (clang only): libFuzzer targets in tests/fuzz, with AddressSanitizer and
# UndefinedBehaviorSanitizer, on a library of the engine files they reach built with coverage for them (the
# rest of the engine need not compile with clang). Build only those targets:
#   CXX=clang++ cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSHEARSTUDY_FUZZ=ON
#   cmake --build build-fuzz -j2 --target fuzz_study fuzz_checkpoint fuzz_checkpoint_seeds fuzz_http
if(SHEARSTUDY_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SHEARSTUDY_FUZZ needs clang (libFuzzer): configure with CXX=clang++")
  endif()
  target_compile_options(shearstudy_sim PUBLIC ${SHEARSTUDY_SANITIZER_FLAGS} -fsanitize=fuzzer-no-link)
  target_link_options(shearstudy_sim PUBLIC ${SHEARSTUDY_SANITIZER_FLAGS})
  add_library(shearstudy_fuzz_engine STATIC engine/study/study.cpp engine/study/study_file.cpp engine/study/value_rules.cpp
                                            engine/study/run_spec_json.cpp engine/study/parameters.cpp
                                            engine/study/study_text.cpp engine/run/checkpoint.cpp
                                            engine/run/run_simulation.cpp engine/run/statistics.cpp)
  target_link_libraries(shearstudy_fuzz_engine PUBLIC shearstudy_sim Eigen3::Eigen nlohmann_json::nlohmann_json
                                                      fmt::fmt)
  target_compile_options(shearstudy_fuzz_engine PRIVATE ${SHEARSTUDY_WARNINGS})
  foreach(target fuzz_study fuzz_checkpoint)
    add_executable(${target} tests/fuzz/${target}.cpp)
    target_link_libraries(${target} PRIVATE shearstudy_fuzz_engine)
    target_compile_options(${target} PRIVATE ${SHEARSTUDY_WARNINGS} -fsanitize=fuzzer)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  endforeach()
  # Writes the checkpoint target's seed corpus: a real checkpoint of tests/fuzz/fuzz_spec.h's run.
  add_executable(fuzz_checkpoint_seeds tests/fuzz/fuzz_checkpoint_seeds.cpp)
  target_link_libraries(fuzz_checkpoint_seeds PRIVATE shearstudy_fuzz_engine)
  # The web server's request handling over the whole engine (the store and analyses StatusApi reads), built by
  # clang with the same instrumentation: cmake --build build-fuzz -j2 --target fuzz_http.
  add_executable(fuzz_http tests/fuzz/fuzz_http.cpp)
  target_link_libraries(fuzz_http PRIVATE shearstudy_engine)
  target_compile_options(fuzz_http PRIVATE ${SHEARSTUDY_WARNINGS} -fsanitize=fuzzer)
  target_link_options(fuzz_http PRIVATE -fsanitize=fuzzer)
endif()
