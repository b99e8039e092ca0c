#include "json_text.h"

#include <algorithm>
#include <cstdint>
#include <cstdio>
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

// Length of the valid UTF-8 sequence starting at s[i] (2 to 4 bytes) and its code point, or 0
// when the bytes there are no valid sequence (overlong forms and surrogates included).
size_t Utf8Sequence(const std::string& s, size_t i, uint32_t* cp) {
  const auto at = [&](size_t k) { return static_cast<unsigned char>(s[k]); };
  const unsigned char c = at(i);
  size_t n = 0;
  unsigned char lo = 0x80, hi = 0xBF;  // the allowed range of the second byte
  if (c >= 0xC2 && c <= 0xDF) {
    n = 2;
  } else if (c >= 0xE0 && c <= 0xEF) {
    n = 3;
    if (c == 0xE0) lo = 0xA0;
    if (c == 0xED) hi = 0x9F;
  } else if (c >= 0xF0 && c <= 0xF4) {
    n = 4;
    if (c == 0xF0) lo = 0x90;
    if (c == 0xF4) hi = 0x8F;
  }
  if (n == 0 || i + n > s.size() || at(i + 1) < lo || at(i + 1) > hi) return 0;
  uint32_t v = c & (0xFF >> (n + 1));
  for (size_t k = 1; k < n; ++k) {
    if ((at(i + k) & 0xC0) != 0x80) return 0;
    v = (v << 6) | (at(i + k) & 0x3F);
  }
  *cp = v;
  return n;
}

// Code points a terminal would act on or that hide or reorder text: C1 controls, zero-width
// and bidirectional formatting characters, line and paragraph separators, the byte order mark.
bool IsInvisibleCodePoint(uint32_t cp) {
  return (cp >= 0x80 && cp <= 0x9F) || (cp >= 0x200B && cp <= 0x200F) ||
         (cp >= 0x2028 && cp <= 0x202E) || (cp >= 0x2060 && cp <= 0x2069) || cp == 0xFEFF;
}

}  // namespace

std::string PrintableForMessage(const std::string& s, size_t max_bytes) {
  std::string out;
  size_t i = 0;
  char buf[16];
  while (i < s.size() && out.size() < max_bytes) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    uint32_t cp = 0;
    const size_t n = c < 0x80 ? 1 : Utf8Sequence(s, i, &cp);
    if (c == '\\') {
      out += "\\\\";
    } else if (c < 0x20 || c == 0x7F || n == 0) {
      std::snprintf(buf, sizeof(buf), "\\x%02X", c);
      out += buf;
    } else if (n > 1 && IsInvisibleCodePoint(cp)) {
      std::snprintf(buf, sizeof(buf), "\\u%04X", static_cast<unsigned>(cp));
      out += buf;
    } else {
      out.append(s, i, n);
    }
    i += n == 0 ? 1 : n;
  }
  if (i < s.size()) out += "... (" + std::to_string(s.size()) + " bytes)";
  return out;
}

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
    return Status::InvalidInput(name + ": duplicate key '" + PrintableForMessage(dup.duplicate) +
                                "'");
  }
  *out = std::move(j);
  return Status::Ok();
}

}  // namespace trimlab::calib
