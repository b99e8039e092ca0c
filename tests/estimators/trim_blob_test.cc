// The device-side trim blob reader: layout, CRC, and rejection of every corruption class.
#include "eigen_guard.h"
#include "trimlab/estimators/trim_blob.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

namespace trimlab {
namespace {

using Bytes = std::vector<uint8_t>;

SensorTrim<float> RandomTrim(std::mt19937* rng, int order) {
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  SensorTrim<float> t;
  t.present = true;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) t.matrix(r, c) = (r == c ? 1.0f : 0.0f) + 0.05f * u(*rng);
  for (int r = 0; r < 3; ++r) t.offset(r) = 40.0f * u(*rng);
  t.temp_order = order;
  if (order > 0) {
    t.temp_ref = 25.0f + u(*rng);
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < order; ++k) t.temp_coeffs(r, k) = 0.01f * u(*rng);
  }
  return t;
}

struct Sample {
  SensorTrim<float> accel, gyro, mag;
  OrientationFilterParams<float> filter;
  Bytes blob;
};

const char kDevice[] = "imu-board-07";
const char kSerial[] = "SN0042";

// Filter parameters that differ from the defaults in every value (the reader must not leave one
// at its default), with awkward floats.
OrientationFilterParams<float> TunedFilter() {
  OrientationFilterParams<float> p;
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    float& v = p.*(kTrimBlobFilterParamMembers<float>[i]);
    v = v * 1.1f + 0.001f * static_cast<float>(i + 1) + 1e-9f;
  }
  p.declination = -0.2617994f;
  return p;
}

void ExpectSameFilter(const OrientationFilterParams<float>& want,
                      const OrientationFilterParams<float>& got) {
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    const float w = want.*(kTrimBlobFilterParamMembers<float>[i]);
    const float g = got.*(kTrimBlobFilterParamMembers<float>[i]);
    EXPECT_EQ(blob_detail::FloatToBits(w), blob_detail::FloatToBits(g))
        << kTrimBlobFilterParamNames[i] << ": " << w << " vs " << g;
  }
}

// A blob with every kind of section: three sensors (temperature orders 2, 1, 0), identity,
// filter parameters, a classifier model and an application-defined section.
Sample MakeSample() {
  std::mt19937 rng(7);
  Sample s;
  s.accel = RandomTrim(&rng, 2);
  s.gyro = RandomTrim(&rng, 1);
  s.mag = RandomTrim(&rng, 0);
  s.filter = TunedFilter();
  TrimBlobIdentity id;
  id.device_id = kDevice;
  id.device_id_size = sizeof(kDevice) - 1;
  id.serial = kSerial;
  id.serial_size = sizeof(kSerial) - 1;
  id.created_unix_s = 1714566896;
  id.trim_id = 0xA1B2C3D4u;
  const uint8_t model[3] = {9, 8, 7};
  const uint8_t app[1] = {0x55};
  auto add_all = [&](TrimBlobWriter* w) {
    EXPECT_TRUE(w->AddIdentity(id));
    EXPECT_TRUE(w->AddSensor(kTrimBlobAccelerometer, s.accel));
    EXPECT_TRUE(w->AddSensor(kTrimBlobGyroscope, s.gyro));
    EXPECT_TRUE(w->AddSensor(kTrimBlobMagnetometer, s.mag));
    EXPECT_TRUE(w->AddFilterParams(s.filter));
    EXPECT_TRUE(w->AddSection(kTrimBlobClassifierModel, model, sizeof(model)));
    EXPECT_TRUE(w->AddSection(0x8001, app, sizeof(app)));
  };
  TrimBlobWriter measure(nullptr, 0);
  add_all(&measure);
  const size_t size = measure.Finish();
  s.blob.assign(size, 0xEE);
  TrimBlobWriter w(s.blob.data(), s.blob.size());
  add_all(&w);
  EXPECT_EQ(w.Finish(), size);
  return s;
}

void FixCrc(Bytes* b) {
  const size_t at = b->size() - 4;
  blob_detail::StoreU32(b->data() + at, Crc32(b->data(), at));
}

TrimBlobError Read(const Bytes& b) {
  TrimBlobContents c;
  return ReadTrimBlob(b.data(), b.size(), &c);
}

bool SameBits(float a, float b) {
  return blob_detail::FloatToBits(a) == blob_detail::FloatToBits(b);
}

void ExpectIdentical(const SensorTrim<float>& want, const SensorTrim<float>& got) {
  ASSERT_TRUE(got.present);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) EXPECT_TRUE(SameBits(want.matrix(r, c), got.matrix(r, c)));
    EXPECT_TRUE(SameBits(want.offset(r), got.offset(r)));
    for (int k = 0; k < 2; ++k) EXPECT_TRUE(SameBits(want.temp_coeffs(r, k), got.temp_coeffs(r, k)));
  }
  EXPECT_EQ(want.temp_order, got.temp_order);
  EXPECT_TRUE(SameBits(want.temp_ref, got.temp_ref));
}

TEST(TrimBlobCrc, CheckValueAndChaining) {
  const uint8_t check[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  EXPECT_EQ(Crc32(check, 9), 0xCBF43926u);
  EXPECT_EQ(Crc32(check + 4, 5, Crc32(check, 4)), 0xCBF43926u);
  EXPECT_EQ(Crc32(nullptr, 0), 0u);
}

TEST(TrimBlob, RoundTripIsBitIdenticalWithoutHeap) {
  const Sample s = MakeSample();
  TrimBlobContents c;
  TrimBlobError e = TrimBlobError::kTooShort;
  TRIMLAB_EXPECT_NO_MALLOC(e = ReadTrimBlob(s.blob.data(), s.blob.size(), &c));
  ASSERT_EQ(e, TrimBlobError::kOk) << TrimBlobErrorMessage(e);
  ExpectIdentical(s.accel, c.trims.accelerometer);
  ExpectIdentical(s.gyro, c.trims.gyroscope);
  ExpectIdentical(s.mag, c.trims.magnetometer);
  ASSERT_TRUE(c.has_identity);
  EXPECT_EQ(std::string(c.identity.device_id, c.identity.device_id_size), kDevice);
  EXPECT_EQ(std::string(c.identity.serial, c.identity.serial_size), kSerial);
  EXPECT_EQ(c.identity.created_unix_s, 1714566896);
  EXPECT_EQ(c.identity.trim_id, 0xA1B2C3D4u);
  ASSERT_TRUE(c.has_filter_params);
  EXPECT_EQ(c.filter_param_count, kTrimBlobFilterParamCount);
  ExpectSameFilter(s.filter, c.filter_params);
  ASSERT_TRUE(c.filter_parameters.present);
  EXPECT_EQ(c.filter_parameters.size, 4u + 4u * kTrimBlobFilterParamCount);
  ASSERT_TRUE(c.classifier_model.present);
  EXPECT_EQ(c.classifier_model.size, 3u);
  EXPECT_EQ(c.section_count, 7);
  EXPECT_EQ(c.unknown_section_count, 1);
  TrimBlobSectionRef app;
  ASSERT_TRUE(FindTrimBlobSection(s.blob.data(), s.blob.size(), 0x8001, &app));
  ASSERT_EQ(app.size, 1u);
  EXPECT_EQ(app.data[0], 0x55);
  EXPECT_FALSE(FindTrimBlobSection(s.blob.data(), s.blob.size(), 0x8002, &app));

  // The decoded trims apply exactly as the originals.
  const Eigen::Vector3f raw(12.5f, -3.25f, 40.0f);
  EXPECT_EQ(c.trims.accelerometer.Apply(raw, 31.0f), s.accel.Apply(raw, 31.0f));
  EXPECT_EQ(c.trims.magnetometer.Apply(raw), s.mag.Apply(raw));
}

TEST(TrimBlob, SizesFollowTheLayout) {
  const Sample s = MakeSample();
  // 16 container + (8+80) + (8+68) + (8+52) + identity (8+16+12+6+2 pad) + filter (8+4+25*4)
  // + (8+3+1) + (8+1+3)
  EXPECT_EQ(s.blob.size(), 16u + 88 + 76 + 60 + 44 + 112 + 12 + 12);
  EXPECT_EQ(s.blob.size() % 4, 0u);
  EXPECT_EQ(blob_detail::LoadU32(s.blob.data() + 8), s.blob.size() - 16);
}

TEST(TrimBlob, EmptyBlobIsValid) {
  Bytes b(kTrimBlobMinSize);
  TrimBlobWriter w(b.data(), b.size());
  ASSERT_EQ(w.Finish(), kTrimBlobMinSize);
  TrimBlobContents c;
  ASSERT_EQ(ReadTrimBlob(b.data(), b.size(), &c), TrimBlobError::kOk);
  EXPECT_FALSE(c.trims.magnetometer.present);
  EXPECT_FALSE(c.has_identity);
  // An identity-free trim applies as the identity mapping.
  EXPECT_EQ(c.trims.gyroscope.Apply(Eigen::Vector3f(1, 2, 3)), Eigen::Vector3f(1, 2, 3));
}

// The layout pinned byte for byte (the example in docs/trim-format.md): a magnetometer with
// matrix diag(1, 2, 0.5), offset (10, -20, 0.25), no temperature terms.
TEST(TrimBlob, GoldenBytes) {
  SensorTrim<float> mag;
  mag.present = true;
  mag.matrix = Eigen::Vector3f(1.0f, 2.0f, 0.5f).asDiagonal();
  mag.offset = Eigen::Vector3f(10.0f, -20.0f, 0.25f);
  uint8_t buf[76];
  TrimBlobWriter w(buf, sizeof(buf));
  ASSERT_TRUE(w.AddSensor(kTrimBlobMagnetometer, mag));
  ASSERT_EQ(w.Finish(), 76u);
  std::string hex;
  char two[3];
  for (uint8_t byte : buf) {
    std::snprintf(two, sizeof(two), "%02x", byte);
    hex += two;
  }
  EXPECT_EQ(hex,
            "5452494d" "0100" "0100" "3c000000"            // magic, version 1, 1 section, L = 60
            "0300" "0000" "34000000"                       // id 3, flags 0, body 52
            "0000803f" "00000000" "00000000"               // matrix row 0: 1 0 0
            "00000000" "00000040" "00000000"               // row 1: 0 2 0
            "00000000" "00000000" "0000003f"               // row 2: 0 0 0.5
            "00002041" "0000a0c1" "0000803e"               // offset 10 -20 0.25
            "00000000"                                     // order 0, reserved
            "54057f83");                                   // CRC-32 of bytes 0..71
  // Independent check of the CRC value (the reference CRC-32 of Python's zlib gives 0x837f0554).
  EXPECT_EQ(blob_detail::LoadU32(buf + 72), 0x837f0554u);
}

TEST(TrimBlob, EverySingleByteCorruptionIsRejected) {
  const Sample s = MakeSample();
  ASSERT_EQ(Read(s.blob), TrimBlobError::kOk);
  int accepted = 0;
  for (size_t i = 0; i < s.blob.size(); ++i) {
    for (int x = 1; x < 256; ++x) {
      Bytes b = s.blob;
      b[i] ^= static_cast<uint8_t>(x);
      if (Read(b) == TrimBlobError::kOk) ++accepted;
    }
  }
  EXPECT_EQ(accepted, 0);
}

TEST(TrimBlob, TruncationAndTrailingBytesAreRejected) {
  const Sample s = MakeSample();
  for (size_t n = 0; n < s.blob.size(); ++n) {
    const Bytes b(s.blob.begin(), s.blob.begin() + n);
    const TrimBlobError e = Read(b);
    EXPECT_TRUE(e == TrimBlobError::kTooShort || e == TrimBlobError::kLengthMismatch)
        << n << ": " << TrimBlobErrorMessage(e);
  }
  for (int extra = 1; extra <= 8; ++extra) {
    Bytes b = s.blob;
    b.insert(b.end(), extra, 0);
    EXPECT_EQ(Read(b), TrimBlobError::kLengthMismatch) << extra;
    // Trailing bytes stay corrupt even when a CRC is appended after them.
    FixCrc(&b);
    EXPECT_EQ(Read(b), TrimBlobError::kLengthMismatch) << extra;
  }
  EXPECT_EQ(ReadTrimBlob(nullptr, 100, nullptr), TrimBlobError::kTooShort);
}

TEST(TrimBlob, WrongMagicOrVersionIsRejectedEvenWithAValidCrc) {
  const Sample s = MakeSample();
  for (uint16_t v : {0, 2, 0x0100, 0xFFFF}) {
    Bytes b = s.blob;
    blob_detail::StoreU16(b.data() + 4, v);
    FixCrc(&b);
    EXPECT_EQ(Read(b), TrimBlobError::kUnsupportedVersion) << v;
  }
  Bytes b = s.blob;
  b[3] = 'B';
  FixCrc(&b);
  EXPECT_EQ(Read(b), TrimBlobError::kBadMagic);
}

// Structural checks behind the CRC: blobs a buggy writer could produce with a correct CRC.
class TrimBlobStructure : public ::testing::Test {
 protected:
  // A blob holding only a magnetometer section (body at offset 20).
  Bytes MagOnly(const SensorTrim<float>& t) {
    Bytes b(76);
    TrimBlobWriter w(b.data(), b.size());
    EXPECT_TRUE(w.AddSensor(kTrimBlobMagnetometer, t));
    EXPECT_EQ(w.Finish(), 76u);
    return b;
  }
  SensorTrim<float> mag_ = [] {
    SensorTrim<float> t;
    t.present = true;
    t.offset = Eigen::Vector3f(1, 2, 3);
    return t;
  }();
};

TEST_F(TrimBlobStructure, NonFiniteValuesAreRejected) {
  for (size_t at = 20; at < 20 + 48; at += 4) {
    for (uint32_t bits : {0x7FC00000u, 0x7F800000u, 0xFF800000u}) {
      Bytes b = MagOnly(mag_);
      blob_detail::StoreU32(b.data() + at, bits);
      FixCrc(&b);
      EXPECT_EQ(Read(b), TrimBlobError::kBadValue) << at;
    }
  }
}

TEST_F(TrimBlobStructure, SingularMatrixIsRejected) {
  SensorTrim<float> t = mag_;
  t.matrix.row(2) = t.matrix.row(0);
  EXPECT_EQ(Read(MagOnly(t)), TrimBlobError::kBadValue);
}

TEST_F(TrimBlobStructure, BadOrderReservedBytesAndSizesAreRejected) {
  Bytes b = MagOnly(mag_);
  b[20 + 48] = 3;
  FixCrc(&b);
  EXPECT_EQ(Read(b), TrimBlobError::kBadValue);
  b = MagOnly(mag_);
  b[20 + 48] = 1;  // order 1 needs a 68-byte body
  FixCrc(&b);
  EXPECT_EQ(Read(b), TrimBlobError::kBadSectionSize);
  b = MagOnly(mag_);
  b[20 + 50] = 1;
  FixCrc(&b);
  EXPECT_EQ(Read(b), TrimBlobError::kBadSectionHeader);
}

TEST_F(TrimBlobStructure, SectionHeaderFaultsAreRejected) {
  Bytes b = MagOnly(mag_);
  b[14] = 1;  // flags
  FixCrc(&b);
  EXPECT_EQ(Read(b), TrimBlobError::kBadSectionHeader);
  b = MagOnly(mag_);
  blob_detail::StoreU32(b.data() + 16, 57);  // body overruns the payload
  FixCrc(&b);
  EXPECT_EQ(Read(b), TrimBlobError::kBadSectionHeader);
  b = MagOnly(mag_);
  blob_detail::StoreU32(b.data() + 16, 0xFFFFFFFDu);
  FixCrc(&b);
  EXPECT_EQ(Read(b), TrimBlobError::kBadSectionHeader);
  b = MagOnly(mag_);
  blob_detail::StoreU16(b.data() + 6, 2);  // declares two sections
  FixCrc(&b);
  EXPECT_EQ(Read(b), TrimBlobError::kSectionCountMismatch);
}

TEST_F(TrimBlobStructure, NonZeroPaddingIsRejected) {
  const uint8_t body[1] = {7};
  Bytes b(28);
  TrimBlobWriter w(b.data(), b.size());
  ASSERT_TRUE(w.AddSection(0x9000, body, 1));
  ASSERT_EQ(w.Finish(), 28u);
  ASSERT_EQ(Read(b), TrimBlobError::kOk);
  b[21] = 1;
  FixCrc(&b);
  EXPECT_EQ(Read(b), TrimBlobError::kBadSectionHeader);
}

TEST_F(TrimBlobStructure, DuplicateSectionsAreRejected) {
  // The writer refuses duplicates, so build one by concatenating two section records.
  Bytes one = MagOnly(mag_);
  Bytes b(one.begin(), one.end() - 4);
  b.insert(b.end(), one.begin() + 12, one.end() - 4);
  b.resize(b.size() + 4);
  blob_detail::StoreU16(b.data() + 6, 2);
  blob_detail::StoreU32(b.data() + 8, static_cast<uint32_t>(b.size() - 16));
  FixCrc(&b);
  EXPECT_EQ(Read(b), TrimBlobError::kDuplicateSection);
  TrimBlobWriter w(nullptr, 0);
  EXPECT_TRUE(w.AddSensor(kTrimBlobMagnetometer, mag_));
  EXPECT_FALSE(w.AddSensor(kTrimBlobMagnetometer, mag_));
  EXPECT_EQ(w.Finish(), 0u);
}

TEST_F(TrimBlobStructure, BadIdentityIsRejected) {
  const char id[] = "dev\x01";
  TrimBlobIdentity bad;
  bad.device_id = id;
  bad.device_id_size = 4;
  TrimBlobWriter w(nullptr, 0);
  EXPECT_FALSE(w.AddIdentity(bad));
  bad.device_id_size = 0;
  TrimBlobWriter w2(nullptr, 0);
  EXPECT_FALSE(w2.AddIdentity(bad));
  // A control character smuggled in behind a valid CRC.
  TrimBlobIdentity good;
  good.device_id = "dev1";
  good.device_id_size = 4;
  Bytes b(44);  // 16 + (8 + 16 + 4)
  TrimBlobWriter w3(b.data(), b.size());
  ASSERT_TRUE(w3.AddIdentity(good));
  ASSERT_EQ(w3.Finish(), 44u);
  ASSERT_EQ(Read(b), TrimBlobError::kOk);
  b[20 + 16] = 0x07;
  FixCrc(&b);
  EXPECT_EQ(Read(b), TrimBlobError::kBadValue);
}

// A blob holding only a filter-parameter section with `n` floats (body at offset 20): the
// given values for the ids below kTrimBlobFilterParamCount, 1.5 beyond.
Bytes FilterOnly(const OrientationFilterParams<float>& p, uint16_t n) {
  constexpr uint16_t kMax = 40;
  uint8_t body[4 + 4 * kMax] = {};
  EXPECT_LE(n, kMax);
  if (n > kMax) n = kMax;
  blob_detail::StoreU16(body, n);
  for (uint16_t i = 0; i < n; ++i) {
    const float v = i < kTrimBlobFilterParamCount ? p.*(kTrimBlobFilterParamMembers<float>[i]) : 1.5f;
    blob_detail::StoreU32(body + 4 + 4 * i, blob_detail::FloatToBits(v));
  }
  const uint32_t size = 4u + 4u * n;
  Bytes b(kTrimBlobMinSize + kTrimBlobSectionHeaderSize + size);
  TrimBlobWriter w(b.data(), b.size());
  EXPECT_TRUE(w.AddSection(kTrimBlobFilterParameters, body, size));
  EXPECT_EQ(w.Finish(), b.size());
  return b;
}

TEST(TrimBlobFilter, OlderAndNewerBlobsDecode) {
  const OrientationFilterParams<float> tuned = TunedFilter();
  const OrientationFilterParams<float> defaults;
  // An older blob with the first 10 parameters: those are read, the rest keep their defaults.
  TrimBlobContents c;
  Bytes b = FilterOnly(tuned, 10);
  ASSERT_EQ(ReadTrimBlob(b.data(), b.size(), &c), TrimBlobError::kOk);
  EXPECT_EQ(c.filter_param_count, 10);
  OrientationFilterParams<float> want = defaults;
  for (int i = 0; i < 10; ++i) {
    want.*(kTrimBlobFilterParamMembers<float>[i]) = tuned.*(kTrimBlobFilterParamMembers<float>[i]);
  }
  ExpectSameFilter(want, c.filter_params);
  // A newer blob with 3 parameters this reader does not know: they are skipped.
  b = FilterOnly(tuned, kTrimBlobFilterParamCount + 3);
  ASSERT_EQ(ReadTrimBlob(b.data(), b.size(), &c), TrimBlobError::kOk);
  EXPECT_EQ(c.filter_param_count, kTrimBlobFilterParamCount + 3);
  ExpectSameFilter(tuned, c.filter_params);
  // No section: has_filter_params is false and the params are the defaults.
  Bytes empty(kTrimBlobMinSize);
  TrimBlobWriter w(empty.data(), empty.size());
  ASSERT_EQ(w.Finish(), kTrimBlobMinSize);
  ASSERT_EQ(ReadTrimBlob(empty.data(), empty.size(), &c), TrimBlobError::kOk);
  EXPECT_FALSE(c.has_filter_params);
  ExpectSameFilter(defaults, c.filter_params);
}

TEST(TrimBlobFilter, MalformedSectionsAreRejectedBehindAValidCrc) {
  const OrientationFilterParams<float> tuned = TunedFilter();
  Bytes b = FilterOnly(tuned, kTrimBlobFilterParamCount);
  ASSERT_EQ(Read(b), TrimBlobError::kOk);
  // Count disagreeing with the body length, count 0, non-zero flags.
  Bytes bad = b;
  blob_detail::StoreU16(bad.data() + 20, kTrimBlobFilterParamCount - 1);
  FixCrc(&bad);
  EXPECT_EQ(Read(bad), TrimBlobError::kBadSectionSize);
  bad = b;
  blob_detail::StoreU16(bad.data() + 20, 0);
  FixCrc(&bad);
  EXPECT_EQ(Read(bad), TrimBlobError::kBadSectionSize);
  bad = b;
  bad[22] = 1;
  FixCrc(&bad);
  EXPECT_EQ(Read(bad), TrimBlobError::kBadSectionHeader);
  // Every value non-finite in turn, and just outside its range on either side (below a
  // positive minimum, and the sign rules: 0 where the minimum is positive, -1e-3 where it is 0);
  // the limits themselves are accepted.
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    bad = b;
    blob_detail::StoreU32(bad.data() + 24 + 4 * i, 0x7FC00000u);
    FixCrc(&bad);
    EXPECT_EQ(Read(bad), TrimBlobError::kBadValue) << kTrimBlobFilterParamNames[i];
    const float lo = kOrientationFilterParamMin<float>[i], hi = kOrientationFilterParamMax<float>[i];
    std::vector<float> outside = {std::nextafter(lo, -INFINITY), std::nextafter(hi, INFINITY)};
    if (lo > 0.0f) outside.push_back(0.0f);
    if (lo == 0.0f) outside.push_back(-1e-3f);
    for (float v : outside) {
      bad = b;
      blob_detail::StoreU32(bad.data() + 24 + 4 * i, blob_detail::FloatToBits(v));
      FixCrc(&bad);
      EXPECT_EQ(Read(bad), TrimBlobError::kBadValue) << kTrimBlobFilterParamNames[i] << " = " << v;
    }
    for (float v : {lo, hi}) {
      Bytes ok = b;
      blob_detail::StoreU32(ok.data() + 24 + 4 * i, blob_detail::FloatToBits(v));
      FixCrc(&ok);
      EXPECT_EQ(Read(ok), TrimBlobError::kOk) << kTrimBlobFilterParamNames[i] << " = " << v;
    }
  }
  // A non-finite value beyond the known ids is refused too.
  bad = FilterOnly(tuned, kTrimBlobFilterParamCount + 1);
  blob_detail::StoreU32(bad.data() + 24 + 4 * kTrimBlobFilterParamCount, 0x7F800000u);
  FixCrc(&bad);
  EXPECT_EQ(Read(bad), TrimBlobError::kBadValue);
  // The writer refuses what the reader would.
  OrientationFilterParams<float> p = tuned;
  p.accel_noise = 0.0f;
  TrimBlobWriter w(nullptr, 0);
  EXPECT_FALSE(w.AddFilterParams(p));
  p = tuned;
  p.mag_ref_tau = std::nanf("");
  TrimBlobWriter w2(nullptr, 0);
  EXPECT_FALSE(w2.AddFilterParams(p));
}

TEST(TrimBlobFilter, TableCoversEveryParameter) {
  // Each member appears once; together they cover the whole struct (a parameter added to
  // OrientationFilterParams needs an id here).
  static_assert(sizeof(OrientationFilterParams<float>) == 4 * kTrimBlobFilterParamCount,
                "OrientationFilterParams<float> has members without a blob id");
  OrientationFilterParams<float> p;
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    p.*(kTrimBlobFilterParamMembers<float>[i]) = static_cast<float>(i);
  }
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    EXPECT_EQ(p.*(kTrimBlobFilterParamMembers<float>[i]), static_cast<float>(i))
        << kTrimBlobFilterParamNames[i] << " shares a member with another id";
  }
  // The defaults pass their own ranges, in float and in double, and are the table's defaults.
  const OrientationFilterParams<float> d;
  const OrientationFilterParams<double> dd;
  for (uint16_t i = 0; i < kTrimBlobFilterParamCount; ++i) {
    EXPECT_TRUE(TrimBlobFilterParamValueOk(i, d.*(kTrimBlobFilterParamMembers<float>[i])))
        << kTrimBlobFilterParamNames[i];
    EXPECT_TRUE(OrientationFilterParamInRange(i, dd.*(kOrientationFilterParamMembers<double>[i])))
        << kTrimBlobFilterParamNames[i];
    EXPECT_EQ(dd.*(kOrientationFilterParamMembers<double>[i]),
              kOrientationFilterParamSpecs[i].default_value)
        << kTrimBlobFilterParamNames[i];
    EXPECT_STREQ(kOrientationFilterParamSpecs[i].name, kTrimBlobFilterParamNames[i]);
  }
  EXPECT_FALSE(OrientationFilterParamInRange(kOrientationFilterParamCount, 1.0f));
}

TEST(TrimBlobWriter, SmallBufferReportsTheSizeNeeded) {
  const Sample s = MakeSample();
  SensorTrim<float> t;
  t.present = true;
  Bytes small(40);
  TrimBlobWriter w(small.data(), small.size());
  w.AddSensor(kTrimBlobGyroscope, t);
  EXPECT_EQ(w.Finish(), 0u);
  EXPECT_EQ(w.required_size(), 76u);
  SensorTrim<float> nan = t;
  nan.offset(1) = std::nanf("");
  TrimBlobWriter w2(nullptr, 0);
  EXPECT_FALSE(w2.AddSensor(kTrimBlobGyroscope, nan));
  EXPECT_FALSE(w2.AddSensor(0x0020, t));
}

}  // namespace
}  // namespace trimlab
