#pragma once
// The depth fill behind reconstruct_surfaces, apart so that OpenCV stays out of the job's headers.
#include <opencv2/core/mat.hpp>
#include <string>

namespace roomtrace {

// Fills the cells of `mask` (CV_8U, 255 = fill) in a 16-bit depth image: cells within
// radius_px of a measured cell by the mean of the measured cells around them, the rest by
// cv::inpaint (telea | ns).
cv::Mat fill_depth(const cv::Mat& depth, const cv::Mat& mask, double radius_px, const std::string& method);

}  // namespace roomtrace
