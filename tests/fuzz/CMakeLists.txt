# Fuzz harnesses of the api layer and the numerical core (see README.md).
#
# With clang and -DEFEPLAN_FUZZ=ON (scripts/fuzz.sh, build/fuzz) each harness
# is a libFuzzer binary under ASan + UBSan. In every other build each harness
# is linked with a small replay main instead, and CTest replays the committed
# corpus (fuzz_replay_request, fuzz_replay_core), so the corpus is a
# regression suite in every test run; fuzz_short runs scripts/fuzz.sh --short.
if(NOT TARGET efeplan::api)
  return()  # configured with EFEPLAN_BUILD_SERVER=OFF
endif()

# request, core: the api layer and the numerical core; head: the front
# door's request-head parser, header policy and chunked decoder.
set(_efeplan_fuzz_harnesses request core head)

if(EFEPLAN_FUZZ)
  # Comparison tracing guides libFuzzer through the JSON parser and the
  # validators; in the numerical core's Eigen loops it only costs time (a
  # third of each fuzz_core execution), so the core and its harness go
  # without it.
  target_compile_options(efeplan_planner PRIVATE -fno-sanitize-coverage=trace-cmp)
endif()

foreach(h IN LISTS _efeplan_fuzz_harnesses)
  if(EFEPLAN_FUZZ)
    add_executable(fuzz_${h} fuzz_${h}.cpp)
    target_compile_options(fuzz_${h} PRIVATE -fsanitize=fuzzer,address,undefined
                           -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
    target_link_options(fuzz_${h} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(fuzz_${h} PRIVATE efeplan::api efeplan::warnings)
    if(h STREQUAL "head")
      target_link_libraries(fuzz_${h} PRIVATE efeplan::server)
    endif()
    if(h STREQUAL "core")
      target_compile_options(fuzz_${h} PRIVATE -fno-sanitize-coverage=trace-cmp)
    endif()
  else()
    add_executable(efeplan-fuzz-replay-${h} fuzz_${h}.cpp replay_main.cpp)
    target_link_libraries(efeplan-fuzz-replay-${h} PRIVATE efeplan::api efeplan::warnings)
    if(h STREQUAL "head")
      target_link_libraries(efeplan-fuzz-replay-${h} PRIVATE efeplan::server)
    endif()
    add_test(NAME fuzz_replay_${h}
             COMMAND efeplan-fuzz-replay-${h} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/fuzz_${h})
    set_tests_properties(fuzz_replay_${h} PROPERTIES LABELS "fuzz" TIMEOUT 300)
  endif()
endforeach()

if(NOT EFEPLAN_FUZZ)
  # A short libFuzzer run of every harness (20 s each) in its own build
  # (build/fuzz); skipped (77) where clang-14 or its libFuzzer runtime is
  # missing.
  add_test(NAME fuzz_short COMMAND ${PROJECT_SOURCE_DIR}/scripts/fuzz.sh --short)
  # Its first run builds build/fuzz with clang (minutes on two cores).
  # It runs alone (RUN_SERIAL) so that its compile does not slow the
  # timing-sensitive server tests.
  set_tests_properties(fuzz_short PROPERTIES LABELS "fuzz" TIMEOUT 2400 SKIP_RETURN_CODE 77
                       RUN_SERIAL TRUE)
endif()
