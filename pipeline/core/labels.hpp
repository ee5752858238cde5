#pragma once
// The occupancy classes of a surface cell and the fixed palette of the label images
// (surfaces/<id>_labels.png). Documented in the README; eval reads images back by it.
#include <array>
#include <cstdint>

namespace roomtrace {

// unobserved: no point and no known viewpoint that explains why (a cloud without scanner
// origins); occluded needs a viewpoint whose ray is blocked.
enum class CellLabel : std::uint8_t { none = 0, occupied = 1, occluded = 2, empty = 3, opening = 4, unobserved = 5 };

inline constexpr std::array<std::array<std::uint8_t, 3>, 6> kLabelPalette = {{
    {0, 0, 0},        // none: not part of the surface
    {60, 180, 75},    // occupied: green
    {230, 25, 75},    // occluded: red
    {255, 255, 255},  // empty: white
    {0, 130, 200},    // opening: blue
    {145, 145, 145},  // unobserved: grey
}};

// The class of a palette colour; none for any other colour.
inline CellLabel label_of_colour(std::uint8_t r, std::uint8_t g, std::uint8_t b) {
  for (std::size_t k = 0; k < kLabelPalette.size(); ++k)
    if (kLabelPalette[k][0] == r && kLabelPalette[k][1] == g && kLabelPalette[k][2] == b) return static_cast<CellLabel>(k);
  return CellLabel::none;
}

}  // namespace roomtrace
