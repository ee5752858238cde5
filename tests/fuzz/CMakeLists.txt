# libFuzzer targets; configure a separate tree with clang:
#   CXX=clang++ cmake -S . -B build-fuzz -DROOMTRACE_FUZZ=ON -DROOMTRACE_TESTS=OFF -DROOMTRACE_BENCH=OFF
foreach(t ply pcd manifest text las e57)
  add_executable(fuzz_${t} fuzz_${t}.cpp)
  target_link_libraries(fuzz_${t} PRIVATE roomtrace_io -fsanitize=fuzzer)
endforeach()
