find_package(OpenCV REQUIRED COMPONENTS core)  # cv::setNumThreads (set_job_threads)
add_library(roomtrace_job STATIC job.cpp progress.cpp budget.cpp replayed_points.cpp)
target_link_libraries(roomtrace_job PUBLIC roomtrace_io roomtrace_ingest roomtrace_preprocess roomtrace_planes roomtrace_room roomtrace_occlusion roomtrace_openings roomtrace_reconstruct roomtrace_export roomtrace_export_plan
  PRIVATE opencv_core)
