// Strict JSON parsing for the documents trimlab reads (trim files, FILTER.json): a syntax error
// names the line and column, duplicate keys and nesting deeper than kMaxJsonDepth are refused
// (nlohmann-json would keep the last duplicate silently and recurse without bound).
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "trimlab/datasets/status.h"

namespace trimlab::calib {

constexpr int kMaxJsonDepth = 32;

// Messages start with `name` (the file): "NAME:LINE:COLUMN: not valid JSON: ...",
// "NAME: duplicate key 'a.b'", "NAME: JSON nested deeper than 32 levels".
Status ParseJsonText(const std::string& text, const std::string& name, nlohmann::json* out);

}  // namespace trimlab::calib
