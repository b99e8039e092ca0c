// Trim blob: the binary container a device stores its trims in, with a reader that validates it
// and a writer that builds it into a caller's buffer. The byte layout is specified in
// docs/trim-format.md ("Blob layout") so firmware can also read it without this header:
//
//   offset  size  field
//   0       4     magic "TRIM" (0x54 0x52 0x49 0x4D)
//   4       2     format version (1), little-endian like every multi-byte field
//   6       2     number of sections
//   8       4     payload length L: bytes of sections between offset 12 and the CRC (L % 4 == 0)
//   12      L     sections: u16 id, u16 flags (0), u32 body length B, B body bytes, zero padding
//                 to the next multiple of 4
//   12+L    4     CRC-32 (IEEE 802.3: reflected polynomial 0xEDB88320, init and xorout
//                 0xFFFFFFFF; "123456789" -> 0xCBF43926) over bytes [0, 12+L)
//
// A blob is exactly 16 + L bytes: shorter (truncated) or longer (trailing bytes) is corrupt.
// Sensor sections hold SensorTrim<float> (estimators/trim.h); the filter-parameter section holds
// OrientationFilterParams<float> (estimators/orientation_filter.h) as a count and floats by
// parameter id; section ids are in TrimBlobId.
//
// Header-only, no heap, no exceptions, no RTTI, no printing. Multi-byte values are assembled from
// bytes with shifts, so the code is independent of the host's endianness and alignment; floats
// are IEEE-754 binary32 (checked at compile time).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>

#include "trimlab/estimators/orientation_filter.h"
#include "trimlab/estimators/trim.h"

namespace trimlab {

static_assert(std::numeric_limits<float>::is_iec559 && sizeof(float) == 4,
              "the trim blob stores IEEE-754 binary32 floats");

// Section ids (u16). Readers skip ids they do not know, so new sections never break old readers.
enum TrimBlobId : uint16_t {
  kTrimBlobAccelerometer = 0x0001,  // SensorTrim (body 52, 68 or 80 bytes)
  kTrimBlobGyroscope = 0x0002,      // SensorTrim
  kTrimBlobMagnetometer = 0x0003,   // SensorTrim
  // 0x0004-0x000F: reserved for further sensor trims (barometer, ...), same body layout.
  kTrimBlobDeviceIdentity = 0x0010,  // device id, serial, creation time, trim id
  kTrimBlobFilterParameters = 0x0100,  // OrientationFilterParams (body 4 + 4 * count bytes)
  // 0x0101-0x01FF: reserved for further filter parameter sets.
  kTrimBlobClassifierModel = 0x0200,  // classifier model (learning issue); opaque here
  // 0x0201-0x02FF: reserved for further models. 0x8000-0xFFFF: application-defined.
};

inline constexpr uint8_t kTrimBlobMagic[4] = {0x54, 0x52, 0x49, 0x4D};  // "TRIM"
inline constexpr uint16_t kTrimBlobVersion = 1;
inline constexpr size_t kTrimBlobHeaderSize = 12;
inline constexpr size_t kTrimBlobCrcSize = 4;
inline constexpr size_t kTrimBlobSectionHeaderSize = 8;
inline constexpr size_t kTrimBlobMinSize = kTrimBlobHeaderSize + kTrimBlobCrcSize;
// Sensor section bodies: matrix (36) + offset (12) + order and 3 reserved bytes (4), then for
// order >= 1 the reference temperature (4) and 3 * order coefficients.
inline constexpr uint32_t kTrimBlobSensorBodySize[3] = {52, 68, 80};
inline constexpr uint16_t kTrimBlobMaxIdLength = 64;  // device_id and serial, printable ASCII

// ---- orientation-filter parameters (section 0x0100) ----------------------------------------
//
// Body: u16 count N (>= 1), u16 flags (0), then N floats, the float at 4 + 4 * i holding the
// parameter with id i below. Ids are assigned here only and never reused or reordered: a new
// filter parameter gets the next id. A reader takes the ids it knows, leaves parameters the blob
// does not hold (N smaller than it knows: an older blob) at their defaults, and skips ids beyond
// the ones it knows (a newer blob), after checking that they are finite.
// The ids, names, units and ranges are the rows of the one parameter table
// (estimators/orientation_filter_params.h); these names are the blob's view of it.
inline constexpr uint16_t kTrimBlobFilterParamCount = kOrientationFilterParamCount;
static_assert(kTrimBlobFilterParamCount == 25,
              "a filter parameter was added: give it the next id and update docs/trim-format.md");

// Member of OrientationFilterParams<T> per parameter id.
template <typename T>
inline constexpr auto& kTrimBlobFilterParamMembers = kOrientationFilterParamMembers<T>;
// Names (as in FILTER.json) and units per parameter id, for tools and documentation. The reader
// does not use them, so they cost a device nothing unless it prints them.
inline constexpr auto& kTrimBlobFilterParamNames = kOrientationFilterParamNames;
inline constexpr auto& kTrimBlobFilterParamUnits = kOrientationFilterParamUnits;

// Whether `v` is an acceptable value for parameter `id` (finite and within the table's range).
template <typename T>
inline bool TrimBlobFilterParamValueOk(uint16_t id, const T& v) {
  return OrientationFilterParamInRange(id, v);
}

enum class TrimBlobError : uint8_t {
  kOk = 0,
  kTooShort,            // fewer than 16 bytes
  kBadMagic,            // not "TRIM"
  kUnsupportedVersion,  // a format version this reader does not know
  kLengthMismatch,      // payload length disagrees with the blob size (truncated/trailing bytes)
  kBadCrc,              // CRC-32 mismatch: the bytes were altered
  kBadSectionHeader,    // a section runs past the payload, or flags/padding are not zero
  kSectionCountMismatch,
  kDuplicateSection,    // a known section appears twice
  kBadSectionSize,      // a known section's body has the wrong length
  kBadValue,            // non-finite number, singular matrix, bad order or identity string
};

inline const char* TrimBlobErrorMessage(TrimBlobError e) {
  switch (e) {
    case TrimBlobError::kOk: return "ok";
    case TrimBlobError::kTooShort: return "truncated: shorter than the 16-byte minimum";
    case TrimBlobError::kBadMagic: return "not a trim blob (magic is not \"TRIM\")";
    case TrimBlobError::kUnsupportedVersion: return "unsupported blob format version";
    case TrimBlobError::kLengthMismatch:
      return "payload length disagrees with the blob size (truncated or trailing bytes)";
    case TrimBlobError::kBadCrc: return "CRC-32 mismatch (corrupt)";
    case TrimBlobError::kBadSectionHeader:
      return "a section header is malformed (overruns the payload or non-zero flags/padding)";
    case TrimBlobError::kSectionCountMismatch:
      return "section count in the header disagrees with the sections present";
    case TrimBlobError::kDuplicateSection: return "a section appears twice";
    case TrimBlobError::kBadSectionSize: return "a section has the wrong body length";
    case TrimBlobError::kBadValue:
      return "a section holds an invalid value (non-finite, singular matrix, bad order or id, "
             "or a filter parameter out of its range)";
  }
  return "unknown error";
}

// ---- byte order and CRC ----------------------------------------------------------------------
namespace blob_detail {

inline uint16_t LoadU16(const uint8_t* p) {
  return static_cast<uint16_t>(p[0] | (static_cast<uint16_t>(p[1]) << 8));
}
inline uint32_t LoadU32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) |
         (static_cast<uint32_t>(p[2]) << 16) | (static_cast<uint32_t>(p[3]) << 24);
}
inline uint64_t LoadU64(const uint8_t* p) {
  return static_cast<uint64_t>(LoadU32(p)) | (static_cast<uint64_t>(LoadU32(p + 4)) << 32);
}
inline bool FiniteBits(uint32_t bits) { return (bits & 0x7F800000u) != 0x7F800000u; }
inline float BitsToFloat(uint32_t bits) {
  float f;
  std::memcpy(&f, &bits, sizeof(f));
  return f;
}
inline uint32_t FloatToBits(float f) {
  uint32_t bits;
  std::memcpy(&bits, &f, sizeof(bits));
  return bits;
}
inline void StoreU16(uint8_t* p, uint16_t v) {
  p[0] = static_cast<uint8_t>(v);
  p[1] = static_cast<uint8_t>(v >> 8);
}
inline void StoreU32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
inline void StoreU64(uint8_t* p, uint64_t v) {
  StoreU32(p, static_cast<uint32_t>(v));
  StoreU32(p + 4, static_cast<uint32_t>(v >> 32));
}
inline constexpr uint32_t Pad4(uint32_t n) { return (n + 3u) & ~3u; }
inline bool PrintableAscii(const uint8_t* p, uint32_t n) {
  for (uint32_t i = 0; i < n; ++i) {
    if (p[i] < 0x20 || p[i] > 0x7E) return false;
  }
  return true;
}

// CRC-32 of the nibble values 0..15 (a 64-byte table instead of the usual 1 KiB).
struct Crc32NibbleTable {
  uint32_t v[16];
  constexpr Crc32NibbleTable() : v() {
    for (uint32_t i = 0; i < 16; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 4; ++k) c = (c & 1u) ? (c >> 1) ^ 0xEDB88320u : (c >> 1);
      v[i] = c;
    }
  }
};
inline constexpr Crc32NibbleTable kCrc32Nibbles{};

}  // namespace blob_detail

// Continues a CRC-32 (IEEE 802.3) over `size` bytes; start with crc = 0. Chaining
// Crc32(b, n2, Crc32(a, n1)) equals the CRC of a followed by b.
inline uint32_t Crc32(const uint8_t* data, size_t size, uint32_t crc = 0) {
  crc = ~crc;
  for (size_t i = 0; i < size; ++i) {
    crc ^= data[i];
    crc = (crc >> 4) ^ blob_detail::kCrc32Nibbles.v[crc & 15u];
    crc = (crc >> 4) ^ blob_detail::kCrc32Nibbles.v[crc & 15u];
  }
  return ~crc;
}

// ---- what a blob holds -----------------------------------------------------------------------

// Device identity (section 0x0010). Strings point into the blob (not NUL-terminated).
struct TrimBlobIdentity {
  const char* device_id = nullptr;
  uint16_t device_id_size = 0;  // 1..64 printable ASCII bytes
  const char* serial = nullptr;
  uint16_t serial_size = 0;  // 0..64 (0: no serial)
  int64_t created_unix_s = 0;  // creation time of the trim file, seconds since 1970-01-01 UTC
  uint32_t trim_id = 0;  // CRC-32 of the canonical JSON the blob was exported from
};

// An opaque section's body inside the blob.
struct TrimBlobSectionRef {
  bool present = false;
  const uint8_t* data = nullptr;
  uint32_t size = 0;
};

struct TrimBlobContents {
  TrimBundle<float> trims;  // sensor sections; absent sensors have present == false
  bool has_identity = false;
  TrimBlobIdentity identity;
  // Section 0x0100 decoded: the parameters it holds, the others at their defaults (all defaults
  // when the blob has no such section, has_filter_params == false).
  bool has_filter_params = false;
  OrientationFilterParams<float> filter_params;
  uint16_t filter_param_count = 0;  // N of the section (> kTrimBlobFilterParamCount: newer blob)
  TrimBlobSectionRef filter_parameters;  // section 0x0100, its raw body
  TrimBlobSectionRef classifier_model;   // section 0x0200
  uint16_t section_count = 0;
  uint16_t unknown_section_count = 0;  // sections skipped because their id is not known here
  uint32_t crc = 0;
};

// ---- reader ----------------------------------------------------------------------------------
namespace blob_detail {

inline TrimBlobError ParseSensor(const uint8_t* b, uint32_t size, SensorTrim<float>* out) {
  if (size < kTrimBlobSensorBodySize[0]) return TrimBlobError::kBadSectionSize;
  const uint8_t order = b[48];
  if (order > 2) return TrimBlobError::kBadValue;
  if (size != kTrimBlobSensorBodySize[order]) return TrimBlobError::kBadSectionSize;
  if (b[49] != 0 || b[50] != 0 || b[51] != 0) return TrimBlobError::kBadSectionHeader;
  const uint32_t floats = order == 0 ? 12u : 13u + 3u * order;
  for (uint32_t i = 0; i < floats; ++i) {
    const uint32_t at = i < 12 ? 4 * i : 52 + 4 * (i - 12);
    if (!FiniteBits(LoadU32(b + at))) return TrimBlobError::kBadValue;
  }
  SensorTrim<float> t;
  t.present = true;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) t.matrix(r, c) = BitsToFloat(LoadU32(b + 4 * (3 * r + c)));
  for (int r = 0; r < 3; ++r) t.offset(r) = BitsToFloat(LoadU32(b + 36 + 4 * r));
  t.temp_order = order;
  if (order > 0) {
    t.temp_ref = BitsToFloat(LoadU32(b + 52));
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < order; ++k)
        t.temp_coeffs(r, k) = BitsToFloat(LoadU32(b + 56 + 4 * (r * order + k)));
  }
  const auto& m = t.matrix;
  const float det = m(0, 0) * (m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1)) -
                    m(0, 1) * (m(1, 0) * m(2, 2) - m(1, 2) * m(2, 0)) +
                    m(0, 2) * (m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0));
  if (!(det != 0.0f) || !FiniteBits(FloatToBits(det))) return TrimBlobError::kBadValue;
  *out = t;
  return TrimBlobError::kOk;
}

inline TrimBlobError ParseIdentity(const uint8_t* b, uint32_t size, TrimBlobIdentity* out) {
  if (size < 16) return TrimBlobError::kBadSectionSize;
  const uint16_t id_size = LoadU16(b + 12);
  const uint16_t serial_size = LoadU16(b + 14);
  if (size != 16u + id_size + serial_size) return TrimBlobError::kBadSectionSize;
  if (id_size == 0 || id_size > kTrimBlobMaxIdLength || serial_size > kTrimBlobMaxIdLength ||
      !PrintableAscii(b + 16, static_cast<uint32_t>(id_size) + serial_size)) {
    return TrimBlobError::kBadValue;
  }
  TrimBlobIdentity id;
  const uint64_t created = LoadU64(b);
  std::memcpy(&id.created_unix_s, &created, sizeof(created));
  id.trim_id = LoadU32(b + 8);
  id.device_id = reinterpret_cast<const char*>(b + 16);
  id.device_id_size = id_size;
  id.serial = serial_size > 0 ? reinterpret_cast<const char*>(b + 16 + id_size) : nullptr;
  id.serial_size = serial_size;
  *out = id;
  return TrimBlobError::kOk;
}

// Section 0x0100 (layout at kTrimBlobFilterParamCount): overwrites the parameters the body holds
// in `out`, which keeps the others (the defaults, as ReadTrimBlob passes it). On an error `out`
// may be partly written: ReadTrimBlob then discards it.
inline TrimBlobError ParseFilterParams(const uint8_t* b, uint32_t size,
                                       OrientationFilterParams<float>* out, uint16_t* count) {
  if (size < 4) return TrimBlobError::kBadSectionSize;
  const uint16_t n = LoadU16(b);
  if (LoadU16(b + 2) != 0) return TrimBlobError::kBadSectionHeader;
  if (n == 0 || size != 4u + 4u * n) return TrimBlobError::kBadSectionSize;
  for (uint32_t i = 0; i < n; ++i) {
    const uint32_t bits = LoadU32(b + 4 + 4 * i);
    if (!FiniteBits(bits)) return TrimBlobError::kBadValue;
    if (i >= kTrimBlobFilterParamCount) continue;
    const float v = BitsToFloat(bits);
    if (!TrimBlobFilterParamValueOk(static_cast<uint16_t>(i), v)) return TrimBlobError::kBadValue;
    out->*(kTrimBlobFilterParamMembers<float>[i]) = v;
  }
  *count = n;
  return TrimBlobError::kOk;
}

}  // namespace blob_detail

// Validates a whole blob (magic, version, length, CRC, then every section) and decodes it into
// `out`. On any error `out` is left untouched. Pointers in `out` point into `data`.
inline TrimBlobError ReadTrimBlob(const uint8_t* data, size_t size, TrimBlobContents* out) {
  using namespace blob_detail;
  if (data == nullptr || size < kTrimBlobMinSize) return TrimBlobError::kTooShort;
  if (std::memcmp(data, kTrimBlobMagic, 4) != 0) return TrimBlobError::kBadMagic;
  if (LoadU16(data + 4) != kTrimBlobVersion) return TrimBlobError::kUnsupportedVersion;
  const uint16_t declared_sections = LoadU16(data + 6);
  const uint32_t payload = LoadU32(data + 8);
  if (static_cast<uint64_t>(payload) + kTrimBlobMinSize != size || payload % 4 != 0) {
    return TrimBlobError::kLengthMismatch;
  }
  const size_t crc_at = kTrimBlobHeaderSize + payload;
  const uint32_t crc = Crc32(data, crc_at);
  if (crc != LoadU32(data + crc_at)) return TrimBlobError::kBadCrc;

  TrimBlobContents c;
  c.crc = crc;
  size_t pos = kTrimBlobHeaderSize;
  uint32_t seen = 0;  // bit per known section, to reject duplicates
  uint32_t count = 0;
  while (pos < crc_at) {
    if (crc_at - pos < kTrimBlobSectionHeaderSize) return TrimBlobError::kBadSectionHeader;
    const uint16_t id = LoadU16(data + pos);
    const uint16_t flags = LoadU16(data + pos + 2);
    const uint32_t body_size = LoadU32(data + pos + 4);
    const size_t body_at = pos + kTrimBlobSectionHeaderSize;
    if (flags != 0 || body_size > crc_at - body_at ||
        Pad4(body_size) > crc_at - body_at) {
      return TrimBlobError::kBadSectionHeader;
    }
    const uint8_t* body = data + body_at;
    for (uint32_t i = body_size; i < Pad4(body_size); ++i) {
      if (body[i] != 0) return TrimBlobError::kBadSectionHeader;
    }
    uint32_t bit = 0;
    TrimBlobError e = TrimBlobError::kOk;
    switch (id) {
      case kTrimBlobAccelerometer:
        bit = 1u << 0;
        if (!(seen & bit)) e = ParseSensor(body, body_size, &c.trims.accelerometer);
        break;
      case kTrimBlobGyroscope:
        bit = 1u << 1;
        if (!(seen & bit)) e = ParseSensor(body, body_size, &c.trims.gyroscope);
        break;
      case kTrimBlobMagnetometer:
        bit = 1u << 2;
        if (!(seen & bit)) e = ParseSensor(body, body_size, &c.trims.magnetometer);
        break;
      case kTrimBlobDeviceIdentity:
        bit = 1u << 3;
        if (!(seen & bit)) e = ParseIdentity(body, body_size, &c.identity);
        c.has_identity = true;
        break;
      case kTrimBlobFilterParameters:
        bit = 1u << 4;
        if (!(seen & bit)) {
          e = ParseFilterParams(body, body_size, &c.filter_params, &c.filter_param_count);
        }
        c.has_filter_params = true;
        c.filter_parameters = TrimBlobSectionRef{true, body, body_size};
        break;
      case kTrimBlobClassifierModel:
        bit = 1u << 5;
        c.classifier_model = TrimBlobSectionRef{true, body, body_size};
        break;
      default:
        ++c.unknown_section_count;
        break;
    }
    if (bit != 0) {
      if (seen & bit) return TrimBlobError::kDuplicateSection;
      seen |= bit;
    }
    if (e != TrimBlobError::kOk) return e;
    ++count;
    pos = body_at + Pad4(body_size);
  }
  if (count != declared_sections) return TrimBlobError::kSectionCountMismatch;
  c.section_count = static_cast<uint16_t>(count);
  *out = c;
  return TrimBlobError::kOk;
}

// Finds a section by id in a blob that ReadTrimBlob accepted (for application-defined or future
// sections). Returns false when absent.
inline bool FindTrimBlobSection(const uint8_t* data, size_t size, uint16_t id,
                                TrimBlobSectionRef* out) {
  using namespace blob_detail;
  if (data == nullptr || size < kTrimBlobMinSize) return false;
  const size_t crc_at = size - kTrimBlobCrcSize;
  size_t pos = kTrimBlobHeaderSize;
  while (pos < crc_at && crc_at - pos >= kTrimBlobSectionHeaderSize) {
    const uint32_t body_size = LoadU32(data + pos + 4);
    const size_t body_at = pos + kTrimBlobSectionHeaderSize;
    if (Pad4(body_size) > crc_at - body_at) return false;
    if (LoadU16(data + pos) == id) {
      *out = TrimBlobSectionRef{true, data + body_at, body_size};
      return true;
    }
    pos = body_at + Pad4(body_size);
  }
  return false;
}

// ---- writer ----------------------------------------------------------------------------------

// Builds a blob in a caller-provided buffer. With buffer == nullptr it only measures: Finish()
// then returns the size needed. Add sections, then call Finish() once.
class TrimBlobWriter {
 public:
  TrimBlobWriter(uint8_t* buffer, size_t capacity)
      : buffer_(buffer), capacity_(buffer == nullptr ? 0 : capacity) {
    pos_ = kTrimBlobHeaderSize;
  }

  // Sensor ids 0x0001-0x000F. Fails for a non-finite value or temp_order outside 0..2.
  bool AddSensor(uint16_t id, const SensorTrim<float>& t) {
    using namespace blob_detail;
    if (id == 0 || id > 0x000F || t.temp_order < 0 || t.temp_order > 2) return Fail();
    const int order = t.temp_order;
    uint8_t body[80] = {};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) StoreU32(body + 4 * (3 * r + c), FloatToBits(t.matrix(r, c)));
    for (int r = 0; r < 3; ++r) StoreU32(body + 36 + 4 * r, FloatToBits(t.offset(r)));
    body[48] = static_cast<uint8_t>(order);
    if (order > 0) {
      StoreU32(body + 52, FloatToBits(t.temp_ref));
      for (int r = 0; r < 3; ++r)
        for (int k = 0; k < order; ++k)
          StoreU32(body + 56 + 4 * (r * order + k), FloatToBits(t.temp_coeffs(r, k)));
    }
    const uint32_t size = kTrimBlobSensorBodySize[order];
    for (uint32_t at = 0; at < size; at += 4) {
      if (at != 48 && !FiniteBits(LoadU32(body + at))) return Fail();
    }
    return AddSection(id, body, size);
  }

  bool AddIdentity(const TrimBlobIdentity& id) {
    using namespace blob_detail;
    if (id.device_id == nullptr || id.device_id_size == 0 ||
        id.device_id_size > kTrimBlobMaxIdLength || id.serial_size > kTrimBlobMaxIdLength ||
        (id.serial_size > 0 && id.serial == nullptr) ||
        !PrintableAscii(reinterpret_cast<const uint8_t*>(id.device_id), id.device_id_size) ||
        (id.serial_size > 0 &&
         !PrintableAscii(reinterpret_cast<const uint8_t*>(id.serial), id.serial_size))) {
      return Fail();
    }
    const uint32_t size = 16u + id.device_id_size + id.serial_size;
    if (!BeginSection(kTrimBlobDeviceIdentity, size)) return false;
    uint8_t head[16];
    uint64_t created;
    std::memcpy(&created, &id.created_unix_s, sizeof(created));
    StoreU64(head, created);
    StoreU32(head + 8, id.trim_id);
    StoreU16(head + 12, id.device_id_size);
    StoreU16(head + 14, id.serial_size);
    Put(head, 16);
    Put(reinterpret_cast<const uint8_t*>(id.device_id), id.device_id_size);
    if (id.serial_size > 0) Put(reinterpret_cast<const uint8_t*>(id.serial), id.serial_size);
    PadSection(size);
    return ok_;
  }

  // The orientation-filter parameters (section 0x0100), all kTrimBlobFilterParamCount of them.
  // Fails for a value outside its range (non-finite, or beyond the table's limits).
  bool AddFilterParams(const OrientationFilterParams<float>& p) {
    using namespace blob_detail;
    uint8_t body[4 + 4 * kTrimBlobFilterParamCount];
    StoreU16(body, kTrimBlobFilterParamCount);
    StoreU16(body + 2, 0);
    for (uint32_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
      const float v = p.*(kTrimBlobFilterParamMembers<float>[i]);
      if (!TrimBlobFilterParamValueOk(static_cast<uint16_t>(i), v)) return Fail();
      StoreU32(body + 4 + 4 * i, FloatToBits(v));
    }
    return AddSection(kTrimBlobFilterParameters, body, sizeof(body));
  }

  // Any section with an opaque body (classifier models, application data, or a filter-parameter
  // body built by the caller).
  bool AddSection(uint16_t id, const uint8_t* body, uint32_t size) {
    if (size > 0 && body == nullptr) return Fail();
    if (!BeginSection(id, size)) return false;
    Put(body, size);
    PadSection(size);
    return ok_;
  }

  // Writes the header and the CRC. Returns the blob size, or 0 when an Add failed or the buffer
  // was too small (required_size() then says how much is needed).
  size_t Finish() {
    using namespace blob_detail;
    const size_t payload = pos_ - kTrimBlobHeaderSize;
    required_ = pos_ + kTrimBlobCrcSize;
    if (!ok_ || payload > 0xFFFFFFFFu) return 0;
    if (buffer_ == nullptr) return required_;
    if (required_ > capacity_) {
      ok_ = false;
      return 0;
    }
    std::memcpy(buffer_, kTrimBlobMagic, 4);
    StoreU16(buffer_ + 4, kTrimBlobVersion);
    StoreU16(buffer_ + 6, sections_);
    StoreU32(buffer_ + 8, static_cast<uint32_t>(payload));
    StoreU32(buffer_ + pos_, Crc32(buffer_, pos_));
    return required_;
  }

  bool ok() const { return ok_; }
  size_t required_size() const { return required_; }

 private:
  bool Fail() {
    ok_ = false;
    return false;
  }
  bool BeginSection(uint16_t id, uint32_t size) {
    using namespace blob_detail;
    if (!ok_ || sections_ == 0xFFFF) return Fail();
    if (id >= 0x0001 && id <= 0x0200) {
      const uint32_t bit = id <= 0x000F ? (1u << id) : id == kTrimBlobDeviceIdentity ? (1u << 16)
                           : id == kTrimBlobFilterParameters                      ? (1u << 17)
                           : id == kTrimBlobClassifierModel                       ? (1u << 18)
                                                                                  : 0u;
      if (known_ & bit) return Fail();
      known_ |= bit;
    }
    uint8_t head[8];
    StoreU16(head, id);
    StoreU16(head + 2, 0);
    StoreU32(head + 4, size);
    Put(head, 8);
    ++sections_;
    return ok_;
  }
  void PadSection(uint32_t size) {
    static const uint8_t kZeros[4] = {0, 0, 0, 0};
    Put(kZeros, blob_detail::Pad4(size) - size);
  }
  void Put(const uint8_t* p, size_t n) {
    if (buffer_ != nullptr && ok_) {
      if (pos_ + n + kTrimBlobCrcSize > capacity_) {
        // Keep measuring so required_size() is right, but write nothing more.
        buffer_overflow_ = true;
      } else if (!buffer_overflow_ && n > 0) {
        std::memcpy(buffer_ + pos_, p, n);
      }
    }
    pos_ += n;
  }

  uint8_t* buffer_;
  size_t capacity_;
  size_t pos_ = 0;
  size_t required_ = 0;
  uint16_t sections_ = 0;
  uint32_t known_ = 0;
  bool ok_ = true;
  bool buffer_overflow_ = false;
};

}  // namespace trimlab
