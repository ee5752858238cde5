# The one place OpenCV's image codecs are included for plain PNG reading/writing.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
add_library(roomtrace_imageio STATIC png.cpp)
target_link_libraries(roomtrace_imageio PUBLIC roomtrace_core PRIVATE opencv_core opencv_imgproc opencv_imgcodecs)
