find_package(Boost 1.74 REQUIRED COMPONENTS system)
find_package(prometheus-cpp REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(LibArchive REQUIRED)
add_library(roomtrace_server STATIC config.cpp store.cpp metrics.cpp runner.cpp bundle.cpp http_server.cpp)
target_link_libraries(roomtrace_server PUBLIC roomtrace_core PRIVATE roomtrace_job Boost::system prometheus-cpp::core
  OpenSSL::Crypto SQLite::SQLite3 LibArchive::LibArchive Threads::Threads)
