// The POSES.csv reader (trimlab/datasets/poses.h).
#include "trimlab/datasets/poses.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <string_view>
#include <utility>

#include <Eigen/Geometry>

#include "trimlab/datasets/atomic_file.h"
#include "trimlab/datasets/capture.h"
#include "trimlab/datasets/csv.h"
#include "trimlab/estimators/types.h"

namespace trimlab::datasets {
namespace {

std::string Num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.9g", v);
  return buf;
}

// 1-based line numbers of the header and the data rows of CSV text, by the capture reader's own
// rules: lines split at '\n'; a line empty after trimming blanks (and '\r') or starting with '#'
// is skipped; the first remaining line is the header.
struct CsvLines {
  int header = 0;
  std::vector<int> rows;
};

CsvLines ContentLines(const std::string& text) {
  CsvLines out;
  int line = 0;
  std::size_t start = 0;
  while (start < text.size()) {
    std::size_t nl = text.find('\n', start);
    if (nl == std::string::npos) nl = text.size();
    ++line;
    std::string_view s(text.data() + start, nl - start);
    while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
    while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) {
      s.remove_suffix(1);
    }
    if (!s.empty() && s.front() != '#') {
      if (out.header > 0) {
        out.rows.push_back(line);
      } else {
        out.header = line;
      }
    }
    start = nl + 1;
  }
  return out;
}

// The header's columns: only the schema's, and start,end and mx,my,mz each all or none.
Status CheckColumns(const Capture& table, const std::string& where,
                    const PosesReadOptions& options, bool* interval, bool* field) {
  static const char* kAllowed[] = {"start", "end", "ux", "uy", "uz", "mx", "my", "mz"};
  for (const std::string& column : table.names()) {
    if (std::find(std::begin(kAllowed), std::end(kAllowed), column) == std::end(kAllowed)) {
      return Status::InvalidInput(where + ": unknown column '" + column +
                                  "' (a poses file has start,end,ux,uy,uz and optionally mx,my,mz)");
    }
  }
  for (const char* c : {"ux", "uy", "uz"}) {
    if (!table.Has(c)) {
      return Status::InvalidInput(where + ": missing column '" + c +
                                  "' (a poses file has start,end,ux,uy,uz and optionally mx,my,mz)");
    }
  }
  const int times = table.Has("start") + table.Has("end");
  if (times == 1 || (times == 0 && !options.allow_without_interval)) {
    return Status::InvalidInput(where + ": the interval of each pose needs both columns start,end");
  }
  const int fields = table.Has("mx") + table.Has("my") + table.Has("mz");
  if (fields != 0 && fields != 3) {
    return Status::InvalidInput(where + ": a field direction needs all three columns mx,my,mz");
  }
  *interval = times == 2;
  *field = fields == 3;
  return Status::Ok();
}

Status ParseRow(const Capture& table, std::size_t i, bool interval, bool field,
                const std::string& where, Pose* p) {
  p->has_interval = interval;
  if (interval) {
    p->start_s = table.Column("start")[i];
    p->end_s = table.Column("end")[i];
    if (!(p->end_s > p->start_s)) {
      return Status::InvalidInput(where + ": the interval must have end > start (start = " +
                                  Num(p->start_s) + " s, end = " + Num(p->end_s) + " s)");
    }
  }
  const Eigen::Vector3d up(table.Column("ux")[i], table.Column("uy")[i], table.Column("uz")[i]);
  if (!(up.norm() > 0) || !up.allFinite()) {
    return Status::InvalidInput(where + ": the up direction ux,uy,uz is zero");
  }
  p->up = up.normalized();
  if (!field) return Status::Ok();
  const Eigen::Vector3d m(table.Column("mx")[i], table.Column("my")[i], table.Column("mz")[i]);
  p->has_field = m.norm() > 0;
  if (!p->has_field) return Status::Ok();
  p->field = m.normalized();
  constexpr double kOneDegree = trimlab::kRadPerDeg;
  if (p->field.cross(p->up).norm() < std::sin(kOneDegree)) {
    return Status::InvalidInput(where +
                                ": the field direction mx,my,mz is parallel to the up direction "
                                "(within 1 deg): it adds nothing; give 0,0,0 for no field");
  }
  return Status::Ok();
}

}  // namespace

Status ParsePosesCsv(const std::string& text, const std::string& name, std::vector<Pose>* poses,
                     const PosesReadOptions& options, std::vector<std::string>* notes) {
  CsvReadOptions csv;
  csv.require_increasing_time = false;
  Capture table;
  TRIMLAB_RETURN_IF_ERROR(ParseCaptureCsv(text, name, csv, &table));
  const CsvLines lines = ContentLines(text);
  const std::string header_where = name + ":" + std::to_string(lines.header);
  bool interval = false, field = false;
  TRIMLAB_RETURN_IF_ERROR(CheckColumns(table, header_where, options, &interval, &field));
  if (lines.rows.size() != table.num_samples()) {
    // Cannot happen with the reader's rules; keep messages honest if it ever does.
    return Status::InvalidInput(name + ": could not match rows to lines");
  }
  if (table.num_samples() == 0) return Status::InvalidInput(header_where + ": no poses");
  std::vector<Pose> out;
  for (std::size_t i = 0; i < table.num_samples(); ++i) {
    Pose p;
    p.line = lines.rows[i];
    TRIMLAB_RETURN_IF_ERROR(
        ParseRow(table, i, interval, field, name + ":" + std::to_string(p.line), &p));
    out.push_back(p);
  }
  if (!interval && notes != nullptr) {
    notes->push_back(name + ": a poses file without start,end columns is deprecated and will not "
                            "be read by the next release: add the interval start,end (s) of each "
                            "pose (docs/conventions.md, POSES.csv)");
  }
  *poses = std::move(out);
  return Status::Ok();
}

Status ReadPosesCsv(const std::string& path, std::vector<Pose>* poses,
                    const PosesReadOptions& options, std::vector<std::string>* notes) {
  std::string text;
  TRIMLAB_RETURN_IF_ERROR(ReadFileToString(path, &text));
  return ParsePosesCsv(text, path, poses, options, notes);
}

}  // namespace trimlab::datasets
