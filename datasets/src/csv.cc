#include "trimlab/datasets/csv.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string_view>

#include "trimlab/datasets/atomic_file.h"

namespace trimlab {
namespace {

constexpr size_t kChunkBytes = 1 << 20;
constexpr size_t kMaxLineBytes = 1 << 16;
constexpr size_t kMaxReservedValues = size_t(1) << 24;  // reserved ahead over all columns (128 MB)

enum class RangeKind { kNone, kTime, kAxis, kTemp, kPressure };

RangeKind RangeOf(const std::string& name) {
  if (name == "t") return RangeKind::kTime;
  if (name == "temp") return RangeKind::kTemp;
  if (name == "p") return RangeKind::kPressure;
  if (name.size() == 2 && (name[0] == 'a' || name[0] == 'g' || name[0] == 'm') &&
      (name[1] == 'x' || name[1] == 'y' || name[1] == 'z')) {
    return RangeKind::kAxis;
  }
  return RangeKind::kNone;
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

std::string Printable(std::string_view s) {
  std::string out;
  for (char c : s.substr(0, 40)) {
    const unsigned char u = static_cast<unsigned char>(c);
    if (u >= 32 && u < 127) {
      out += c;
    } else {
      char buf[8];
      std::snprintf(buf, sizeof(buf), "\\x%02x", u);
      out += buf;
    }
  }
  if (s.size() > 40) out += "...";
  return out;
}

// Parses CSV text arriving in pieces. Feed() takes complete lines only.
class CsvParser {
 public:
  CsvParser(std::string name, const CsvReadOptions& options, Capture* capture)
      : name_(std::move(name)), options_(options), capture_(capture) {}

  Status Line(std::string_view line, size_t line_no, bool last_without_newline) {
    if (line.find('\0') != std::string_view::npos) {
      return Error(line_no, "binary data (NUL byte): this is not a text CSV file");
    }
    if (line.size() > kMaxLineBytes) {
      return Error(line_no, "line longer than 64 KiB: this is not a capture CSV file");
    }
    std::string_view content = Trim(line);
    if (content.empty() || content.front() == '#') return Status::Ok();
    if (!have_header_) return Header(content, line_no);
    return Row(content, line_no, last_without_newline);
  }

  Status Finish(size_t lines) {
    if (!have_header_) {
      return Status::InvalidInput(name_ + ": empty file (no header row, no samples)");
    }
    if (rows_ == 0) {
      return Status::InvalidInput(name_ + ":" + std::to_string(header_line_) +
                                  ": header only, the file holds no samples");
    }
    Capture out;
    out.source = name_;
    for (size_t c = 0; c < names_.size(); ++c) {
      out.SetColumn(names_[c], std::move(values_[c]), units_[c]);
    }
    *capture_ = std::move(out);
    return Status::Ok();
  }

 private:
  Status Error(size_t line_no, const std::string& what) const {
    return Status::InvalidInput(name_ + ":" + std::to_string(line_no) + ": " + what);
  }

  Status Header(std::string_view content, size_t line_no) {
    have_header_ = true;
    header_line_ = line_no;
    size_t start = 0;
    while (true) {
      const size_t comma = content.find(',', start);
      std::string_view field =
          Trim(content.substr(start, comma == std::string_view::npos ? std::string_view::npos
                                                                      : comma - start));
      std::string name(field), unit;
      const size_t bracket = name.find('[');
      if (bracket != std::string::npos && name.back() == ']') {
        unit = name.substr(bracket + 1, name.size() - bracket - 2);
        name = std::string(Trim(std::string_view(name).substr(0, bracket)));
      }
      if (name.empty()) return Error(line_no, "header has an empty column name");
      char first = name.front();
      if ((first >= '0' && first <= '9') || first == '-' || first == '+' || first == '.') {
        return Error(line_no, "the first row must be a header of column names, found '" +
                                  Printable(name) + "'");
      }
      for (unsigned char ch : name) {
        if (ch < 32 || ch >= 127) {
          return Error(line_no, "header has a non-printable character in '" + Printable(name) +
                                    "': this is not a text CSV file");
        }
      }
      for (const auto& n : names_) {
        if (n == name) return Error(line_no, "column '" + name + "' appears twice in the header");
      }
      names_.push_back(name);
      units_.push_back(unit);
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
    values_.resize(names_.size());
    kinds_.resize(names_.size());
    for (size_t c = 0; c < names_.size(); ++c) {
      kinds_[c] = RangeOf(names_[c]);
      if (names_[c] == "t") time_col_ = static_cast<int>(c);
    }
    // The size estimate comes from the file, not its content: bound what it may reserve (a
    // sparse file of many GB with a wide header must fail on its content, not on allocation).
    const size_t per_column = std::min(reserve_, kMaxReservedValues / names_.size());
    for (auto& v : values_) v.reserve(per_column);
    TRIMLAB_RETURN_IF_ERROR(CheckTriadUnits(line_no));
    // Missing required columns are reported against the header line.
    std::string missing;
    for (const auto& r : options_.required_columns) {
      bool found = false;
      for (const auto& n : names_) found = found || n == r;
      if (!found) missing += (missing.empty() ? "'" : ", '") + r + "'";
    }
    if (!missing.empty()) {
      std::string have;
      for (const auto& n : names_) have += " " + n;
      return Error(line_no, "missing column " + missing + " needed by this job (header has:" +
                                have + ")");
    }
    return Status::Ok();
  }

  // The three axes of one sensor (ax ay az, gx gy gz, mx my mz) must share one unit.
  Status CheckTriadUnits(size_t line_no) const {
    for (const char sensor : {'a', 'g', 'm'}) {
      std::string first_name, first_unit, listing;
      bool mixed = false;
      for (size_t c = 0; c < names_.size(); ++c) {
        const std::string& n = names_[c];
        if (n.size() != 2 || n[0] != sensor || kinds_[c] != RangeKind::kAxis) continue;
        const std::string unit = units_[c].empty() ? Capture::DefaultUnit(n) : units_[c];
        listing += (listing.empty() ? "" : ", ") + n + "[" + unit + "]";
        if (first_name.empty()) {
          first_name = n;
          first_unit = unit;
        } else if (unit != first_unit) {
          mixed = true;
        }
      }
      if (mixed) {
        return Error(line_no, "the axes of one sensor are in different units (" +
                                  Printable(listing) +
                                  "): convert them to one unit before calibrating");
      }
    }
    return Status::Ok();
  }

  Status Row(std::string_view content, size_t line_no, bool last_without_newline) {
    size_t field = 0, start = 0;
    const size_t n = names_.size();
    while (true) {
      const size_t comma = content.find(',', start);
      const std::string_view raw = content.substr(
          start, comma == std::string_view::npos ? std::string_view::npos : comma - start);
      if (field >= n) {
        size_t count = field + 1;
        for (size_t p = comma; p != std::string_view::npos; p = content.find(',', p + 1)) ++count;
        return Error(line_no, "expected " + std::to_string(n) + " fields (as in the header), found " +
                                  std::to_string(count));
      }
      double v;
      TRIMLAB_RETURN_IF_ERROR(Number(Trim(raw), field, line_no, &v));
      values_[field].push_back(v);
      ++field;
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
    if (field != n) {
      // Undo this row's partial values.
      for (size_t c = 0; c < field; ++c) values_[c].pop_back();
      if (last_without_newline) {
        return Error(line_no, "truncated last line: the file ends mid-row (" +
                                  std::to_string(field) + " of " + std::to_string(n) +
                                  " fields, no final newline)");
      }
      return Error(line_no, "expected " + std::to_string(n) + " fields (as in the header), found " +
                                std::to_string(field));
    }
    if (time_col_ >= 0 && options_.require_increasing_time && rows_ > 0) {
      const auto& t = values_[time_col_];
      if (!(t[rows_] > t[rows_ - 1])) {
        char buf[160];
        std::snprintf(buf, sizeof(buf),
                      "time does not increase: t = %.9g after t = %.9g on the previous sample",
                      t[rows_], t[rows_ - 1]);
        return Error(line_no, buf);
      }
    }
    ++rows_;
    return Status::Ok();
  }

  Status Number(std::string_view text, size_t column, size_t line_no, double* value) const {
    const std::string& col = names_[column];
    if (text.empty()) return Error(line_no, "column '" + col + "' is empty");
    std::string_view digits = text;
    if (digits.front() == '+') digits.remove_prefix(1);
    const char* end = digits.data() + digits.size();
    auto [ptr, ec] = std::from_chars(digits.data(), end, *value);
    if (ec == std::errc::result_out_of_range) {
      return Error(line_no, "column '" + col + "': '" + Printable(text) +
                                "' is out of the range of a double");
    }
    if (ec != std::errc() || ptr != end) {
      return Error(line_no, "column '" + col + "': '" + Printable(text) + "' is not a number");
    }
    if (std::isnan(*value)) return Error(line_no, "column '" + col + "' is NaN");
    if (std::isinf(*value)) return Error(line_no, "column '" + col + "' is infinite");
    if (!options_.check_ranges) return Status::Ok();
    const double v = *value;
    char buf[200];
    switch (kinds_[column]) {
      case RangeKind::kAxis:
        if (std::fabs(v) > options_.max_abs_axis) {
          std::snprintf(buf, sizeof(buf),
                        "column '%s' = %g is beyond any sensor's range (|value| <= %g, SI or counts)",
                        col.c_str(), v, options_.max_abs_axis);
          return Error(line_no, buf);
        }
        break;
      case RangeKind::kTemp:
        if (v < options_.min_temp_c || v > options_.max_temp_c) {
          std::snprintf(buf, sizeof(buf), "temperature %g degC is outside [%g, %g]", v,
                        options_.min_temp_c, options_.max_temp_c);
          return Error(line_no, buf);
        }
        break;
      case RangeKind::kPressure:
        if (v < options_.min_pressure || v > options_.max_pressure) {
          std::snprintf(buf, sizeof(buf), "pressure %g is outside [%g, %g]", v,
                        options_.min_pressure, options_.max_pressure);
          return Error(line_no, buf);
        }
        break;
      case RangeKind::kTime:
        if (std::fabs(v) > options_.max_abs_time) {
          std::snprintf(buf, sizeof(buf), "time %g s is beyond %g s", v, options_.max_abs_time);
          return Error(line_no, buf);
        }
        break;
      case RangeKind::kNone:
        break;
    }
    return Status::Ok();
  }

 public:
  size_t reserve_ = 0;

 private:
  std::string name_;
  const CsvReadOptions& options_;
  Capture* capture_;
  bool have_header_ = false;
  size_t header_line_ = 0;
  std::vector<std::string> names_, units_;
  std::vector<RangeKind> kinds_;
  std::vector<std::vector<double>> values_;
  int time_col_ = -1;
  size_t rows_ = 0;
};

// Splits buffered text into lines and feeds them; keeps the unfinished tail in `pending`.
Status FeedLines(CsvParser& parser, std::string& pending, size_t& line_no, bool at_end) {
  size_t start = 0;
  while (true) {
    const size_t nl = pending.find('\n', start);
    if (nl == std::string::npos) break;
    ++line_no;
    TRIMLAB_RETURN_IF_ERROR(
        parser.Line(std::string_view(pending).substr(start, nl - start), line_no, false));
    start = nl + 1;
  }
  pending.erase(0, start);
  if (pending.size() > kMaxLineBytes && !at_end) {
    return parser.Line(pending, line_no + 1, false);  // reports the over-long line
  }
  if (at_end && !pending.empty()) {
    ++line_no;
    TRIMLAB_RETURN_IF_ERROR(parser.Line(pending, line_no, true));
    pending.clear();
  }
  return Status::Ok();
}

}  // namespace

Status ParseCaptureCsv(const std::string& text, const std::string& name,
                       const CsvReadOptions& options, Capture* capture) {
  CsvParser parser(name, options, capture);
  parser.reserve_ = text.size() / 32;
  std::string pending = text;
  size_t line_no = 0;
  TRIMLAB_RETURN_IF_ERROR(FeedLines(parser, pending, line_no, true));
  return parser.Finish(line_no);
}

Status ReadCaptureCsv(const std::string& path, const CsvReadOptions& options, Capture* capture) {
  TRIMLAB_RETURN_IF_ERROR(CheckRegularInputFile(path));
  RegisterInputCapture(path);
  std::unique_ptr<FILE, int (*)(FILE*)> file(std::fopen(path.c_str(), "rb"), &std::fclose);
  if (!file) {
    return Status::InvalidInput(path + ": cannot open (" + std::strerror(errno) + ")");
  }
  std::fseek(file.get(), 0, SEEK_END);
  const long size = std::ftell(file.get());
  std::fseek(file.get(), 0, SEEK_SET);
  if (size < 0) return Status::InvalidInput(path + ": not a regular file");
  CsvParser parser(path, options, capture);
  parser.reserve_ = static_cast<size_t>(size) / 32;
  std::string pending;
  std::string chunk(kChunkBytes, '\0');
  size_t line_no = 0, read_total = 0;
  while (true) {
    const size_t got = std::fread(chunk.data(), 1, chunk.size(), file.get());
    if (got == 0) {
      if (std::ferror(file.get())) return Status::InvalidInput(path + ": read error");
      break;
    }
    read_total += got;
    pending.append(chunk.data(), got);
    TRIMLAB_RETURN_IF_ERROR(FeedLines(parser, pending, line_no, false));
    if (options.progress && size >= (4L << 20)) options.progress(double(read_total) / double(size));
  }
  TRIMLAB_RETURN_IF_ERROR(FeedLines(parser, pending, line_no, true));
  return parser.Finish(line_no);
}

std::string FormatCaptureCsv(const Capture& capture) {
  std::string out;
  const size_t cols = capture.num_columns(), rows = capture.num_samples();
  out.reserve(rows * cols * 12 + 64);
  for (size_t c = 0; c < cols; ++c) {
    if (c) out += ',';
    const std::string& name = capture.names()[c];
    out += name;
    const std::string& unit = capture.unit(c);
    if (!unit.empty() && unit != Capture::DefaultUnit(name)) out += "[" + unit + "]";
  }
  out += '\n';
  char buf[32];
  for (size_t r = 0; r < rows; ++r) {
    for (size_t c = 0; c < cols; ++c) {
      if (c) out += ',';
      auto res = std::to_chars(buf, buf + sizeof(buf), capture.ColumnAt(c)[r]);
      out.append(buf, res.ptr);
    }
    out += '\n';
  }
  return out;
}

Status WriteCaptureCsv(const std::string& path, const Capture& capture) {
  return WriteFileAtomically(path, FormatCaptureCsv(capture));
}

}  // namespace trimlab
