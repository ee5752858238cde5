add_library(roomtrace_synth STATIC scene.cpp presets.cpp synth.cpp)
target_link_libraries(roomtrace_synth PUBLIC roomtrace_core PRIVATE roomtrace_io roomtrace_imageio Threads::Threads)
