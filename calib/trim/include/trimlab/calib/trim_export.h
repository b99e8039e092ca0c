// Trims for firmware: a validated trim JSON becomes a binary blob (estimators/trim_blob.h,
// layout in docs/trim-format.md), a C header (a static const struct of floats printed so they
// round-trip exactly) or canonical JSON; a blob is verified against its JSON to float precision.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "trimlab/datasets/status.h"
#include "trimlab/estimators/trim_blob.h"

namespace trimlab::calib {

// A section the caller encodes itself (filter parameters, classifier models, application data),
// carried in the blob as it is.
struct BlobExtraSection {
  uint16_t id = 0;
  std::string bytes;
};

// Canonical JSON of a valid trim: keys sorted, 2-space indentation, numbers in their shortest
// round-trip form, one trailing newline. Identical documents give identical bytes.
Status CanonicalTrimJson(const nlohmann::json& trim, const std::string& name, std::string* text);
// The trim id stored in the blob's identity section: CRC-32 of the canonical JSON.
uint32_t TrimIdOf(const std::string& canonical_json);

// The blob of a trim: identity, the sensor sections present, the orientation_filter section
// (blob section 0x0100) when present, then `extra`. Values must fit a float (and filter
// parameters keep their range in float); the result is read back with ReadTrimBlob before it is
// returned. Top-level sections that have no blob encoding yet are listed in `notes` (nothing is
// dropped silently).
Status TrimToBlob(const nlohmann::json& trim, const std::string& name, std::string* blob,
                  std::vector<std::string>* notes,
                  const std::vector<BlobExtraSection>& extra = {});

// The name `trimlab export --format c-header` gives the header's struct unless told otherwise.
inline constexpr const char* kDefaultCHeaderSymbol = "trimlab_device_trim";

// Whether `symbol` can name the header's struct in C99 to C23 and C++17/20: a C identifier of at
// most 63 characters, no reserved word or alternative token (int, class, and), no name reserved
// to the implementation (leading _, double _), no common standard macro (NULL, errno, assert),
// not main, and none of the header's own types (trimlab_trim, ...) or macros (TRIMLAB_...).
Status CheckCHeaderSymbol(const std::string& symbol);

// A C header (C99 and C++) defining `symbol` as a static const trimlab_trim with the trims and
// the orientation-filter parameters (present = 0 and zeros when the trim has none).
// `symbol` must pass CheckCHeaderSymbol.
Status TrimToCHeader(const nlohmann::json& trim, const std::string& name, const std::string& symbol,
                     std::string* header, std::vector<std::string>* notes);

// The shortest decimal that parses back (strtof, or a C compiler) to exactly `f`, always with a
// decimal point or exponent so that a trailing 'f' makes a valid C float literal.
std::string FormatFloatExact(float f);

// Validates blob bytes (as read from `name`); the reader's error becomes a message naming it.
// `contents` points into `blob`, which must outlive it.
Status ReadBlob(const std::string& blob, const std::string& name, TrimBlobContents* contents);
// Checks that a valid blob holds the same trims, filter parameters and identity as the trim
// JSON, to float precision (each blob float within half a float ulp of the JSON value). Mismatches are
// InvalidInput listing what differs; a differing trim id alone is a note.
Status VerifyBlobAgainstTrim(const std::string& blob, const std::string& blob_name,
                             const nlohmann::json& trim, const std::string& trim_name,
                             std::vector<std::string>* notes);
// A readable summary of a valid blob: sections with ids and sizes, identity, totals; with
// `values`, also the filter parameters by name.
std::string DescribeBlob(const std::string& blob, bool values = false);

}  // namespace trimlab::calib
