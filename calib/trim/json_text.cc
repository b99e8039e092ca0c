#include "json_text.h"

#include <algorithm>
#include <functional>
#include <set>
#include <vector>

namespace trimlab::calib {
namespace {

using nlohmann::json;

// Parser callback: records the dotted path of the first duplicate key and refuses over-deep
// nesting.
struct DuplicateKeyCheck {
  struct Frame {
    std::set<std::string> keys;
    std::string current;
  };
  std::vector<Frame> frames;
  std::string duplicate;  // dotted path of the first duplicate key
  bool too_deep = false;

  bool operator()(int depth, json::parse_event_t event, json& parsed) {
    if (depth > kMaxJsonDepth) {
      too_deep = true;
      return false;  // drop the over-deep value; the document is refused below
    }
    if (event == json::parse_event_t::object_start) {
      frames.emplace_back();
    } else if (event == json::parse_event_t::object_end) {
      if (!frames.empty()) frames.pop_back();
    } else if (event == json::parse_event_t::key && !frames.empty()) {
      frames.back().current = parsed.get<std::string>();
      if (!frames.back().keys.insert(frames.back().current).second && duplicate.empty()) {
        for (const auto& f : frames) duplicate += (duplicate.empty() ? "" : ".") + f.current;
      }
    }
    return true;
  }
};

}  // namespace

Status ParseJsonText(const std::string& text, const std::string& name, json* out) {
  DuplicateKeyCheck dup;
  json j;
  try {
    j = json::parse(text, std::ref(dup), /*allow_exceptions=*/true);
  } catch (const json::parse_error& e) {
    // Line and column of the byte where parsing failed.
    const size_t at = e.byte == 0 ? 0 : std::min(e.byte - 1, text.size());
    size_t line = 1, col = 1;
    for (size_t i = 0; i < at; ++i) {
      if (text[i] == '\n') {
        ++line;
        col = 1;
      } else {
        ++col;
      }
    }
    std::string what = e.what();
    const auto colon = what.rfind(": ");
    if (colon != std::string::npos) what = what.substr(colon + 2);
    return Status::InvalidInput(name + ":" + std::to_string(line) + ":" + std::to_string(col) +
                                ": not valid JSON: " + what);
  } catch (const json::exception& e) {
    return Status::InvalidInput(name + ": not valid JSON: " + e.what());
  }
  if (dup.too_deep) {
    return Status::InvalidInput(name + ": JSON nested deeper than " +
                                std::to_string(kMaxJsonDepth) + " levels");
  }
  if (!dup.duplicate.empty()) {
    return Status::InvalidInput(name + ": duplicate key '" + dup.duplicate + "'");
  }
  *out = std::move(j);
  return Status::Ok();
}

}  // namespace trimlab::calib
