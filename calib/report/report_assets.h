// The vendored plotting library, compiled into trimlab_calib. The definitions are generated at build
// time by cmake/EmbedTextFile.cmake from third_party/plotly/plotly-cartesian.min.js (see
// calib/CMakeLists.txt); this header is private to calib/src.
#pragma once

#include <cstddef>
#include <string_view>

namespace trimlab::calib::report_assets {

// plotly.js in pieces; their concatenation, in order, is the file byte for byte.
extern const std::string_view kPlotlyJsChunks[];
extern const std::size_t kPlotlyJsChunkCount;
// Size of the vendored file in bytes (equals the sum of the pieces' sizes).
extern const std::size_t kPlotlyJsSize;
// The library version read from the file's banner, e.g. "4.1.1".
extern const char kPlotlyJsVersion[];

}  // namespace trimlab::calib::report_assets
