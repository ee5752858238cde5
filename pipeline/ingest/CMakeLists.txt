add_library(roomtrace_ingest STATIC ingest.cpp)
target_link_libraries(roomtrace_ingest PUBLIC roomtrace_core PRIVATE Eigen3::Eigen)
