#include "cli/progress_bar.hpp"

#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <iostream>

#include "pipeline/core/sysinfo.hpp"

namespace roomtrace::cli {
namespace {
// Stages whose work is a pass over every input point: their rate is in input points.
bool point_stage(const std::string& s) { return s == "io" || s == "preprocess.voxel"; }

std::string clock_of(double s) {
  char b[32];
  const long t = static_cast<long>(s + 0.5);
  std::snprintf(b, sizeof b, "%ld:%02ld", t / 60, t % 60);
  return b;
}
}  // namespace

ProgressBar::ProgressBar(std::string prefix, std::uint64_t points, bool tty) : prefix_(std::move(prefix)), points_(points), tty_(tty) {}

void ProgressBar::operator()(const std::string& stage, double percent) {
  std::lock_guard<std::mutex> l(m_);
  const double t = now_seconds();
  if (stage != stage_) {
    if (tty_ && !finished_) draw(100, true);  // the stage before ended
    stage_ = stage, t_stage_ = t, pct_ = 0, last_draw_ = -1e300, finished_ = false;
    if (!tty_) std::cerr << prefix_ << stage << "...\n";
  }
  pct_ = std::max(pct_, std::clamp(percent, 0.0, 100.0));  // workers may report out of order
  if (!tty_ || finished_) return;
  if (pct_ >= 100) return draw(100, true);
  if (t - last_draw_ < 0.1) return;  // a few redraws a second are enough for the eye
  last_draw_ = t;
  draw(pct_, false);
}

void ProgressBar::draw(double pct, bool done) {
  const double dt = now_seconds() - t_stage_;
  winsize ws{};
  const int cols = ioctl(2, TIOCGWINSZ, &ws) == 0 && ws.ws_col > 0 ? ws.ws_col : 80;
  char tail[96];
  std::string rate;
  if (point_stage(stage_) && points_ > 0 && dt > 0.05) {
    char b[48];
    std::snprintf(b, sizeof b, "  %.1f M points/s", points_ * pct / 100 / dt / 1e6);
    rate = b;
  }
  if (done) std::snprintf(tail, sizeof tail, " 100%%  %.1f s%s", dt, rate.c_str());
  else if (pct > 0.5 && dt > 0.3) std::snprintf(tail, sizeof tail, " %3.0f%%%s  %s left", pct, rate.c_str(), clock_of(dt * (100 - pct) / pct).c_str());
  else std::snprintf(tail, sizeof tail, " %3.0f%%", pct);
  std::string head = prefix_ + stage_;
  head.resize(std::max<std::size_t>(head.size(), prefix_.size() + 20), ' ');
  // The same width while drawing and when done; the longest tail (" 14%  11.1 M points/s  0:02
  // left") still fits an 80-column terminal, where a wrapped line would not be redrawn.
  const int width = std::clamp(cols - static_cast<int>(head.size()) - 40, 8, 30);
  const int fill = static_cast<int>(width * pct / 100 + 1e-9);
  std::string line = "\r" + head + " [" + std::string(fill, '#') + std::string(width - fill, '-') + "]" + tail + "\033[K";
  if (done) line += "\n";
  std::cerr << line << std::flush;
  open_ = !done, finished_ = done;
}

void ProgressBar::end_line() {
  std::lock_guard<std::mutex> l(m_);
  if (open_) std::cerr << "\n" << std::flush;
  open_ = false;
}

}  // namespace roomtrace::cli
