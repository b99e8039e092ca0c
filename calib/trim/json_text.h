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

// A string from a document (a key, a unit) made safe to print in a message: control characters
// (C0, DEL, C1), invisible and bidirectional formatting characters, invalid UTF-8 and backslashes
// are escaped (\x1B, \u202E, \\), and past `max_bytes` of output the rest is cut off with
// "... (N bytes)". Valid printable UTF-8 stays as it is.
constexpr size_t kMaxEchoBytes = 64;
std::string PrintableForMessage(const std::string& s, size_t max_bytes = kMaxEchoBytes);

}  // namespace trimlab::calib
