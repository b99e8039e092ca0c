// libFuzzer target for the device-side trim blob reader (estimators/trim_blob.h), built and run by
// scripts/fuzz-blob.sh (clang, -fsanitize=fuzzer,address,undefined, -fno-exceptions -fno-rtti).
//
// The first input byte picks the mode: even feeds the remaining bytes as they are (the reader
// must reject garbage without reading out of bounds); odd first repairs the header's payload
// length and the CRC, so mutations reach the section parsers behind the CRC. On every accepted
// blob the decoded contents are checked: pointers inside the blob, trims finite, filter
// parameters within their rules, and writing the decoded trims and filter parameters again
// gives a blob the reader accepts with bit-identical values.
//
// Built with -DTRIM_BLOB_FUZZ_SEEDS it is instead a program that writes seed blobs into a
// directory: trimlab_blob_seeds DIR.
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "trimlab/estimators/trim_blob.h"

namespace {

using trimlab::TrimBlobContents;
using trimlab::TrimBlobError;
using trimlab::TrimBlobWriter;

constexpr size_t kMaxBlob = 1 << 14;
uint8_t g_blob[kMaxBlob];
uint8_t g_copy[kMaxBlob];

void Check(bool ok) {
  if (!ok) __builtin_trap();
}

bool Inside(const void* p, size_t n, const uint8_t* base, size_t size) {
  const auto* b = static_cast<const uint8_t*>(p);
  return b >= base && b + n <= base + size;
}

bool SameBits(float a, float b) { return std::memcmp(&a, &b, sizeof(float)) == 0; }

bool SameTrim(const trimlab::SensorTrim<float>& a, const trimlab::SensorTrim<float>& b) {
  if (a.present != b.present || a.temp_order != b.temp_order) return false;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      if (!SameBits(a.matrix(r, c), b.matrix(r, c))) return false;
    }
    if (!SameBits(a.offset(r), b.offset(r))) return false;
    for (int k = 0; k < a.temp_order; ++k) {
      if (!SameBits(a.temp_coeffs(r, k), b.temp_coeffs(r, k))) return false;
    }
  }
  return a.temp_order == 0 || SameBits(a.temp_ref, b.temp_ref);
}

void CheckAccepted(const uint8_t* blob, size_t size, const TrimBlobContents& c) {
  if (c.has_identity) {
    Check(c.identity.device_id_size >= 1 && c.identity.device_id_size <= 64);
    Check(Inside(c.identity.device_id, c.identity.device_id_size, blob, size));
    if (c.identity.serial_size > 0) {
      Check(Inside(c.identity.serial, c.identity.serial_size, blob, size));
    }
  }
  for (const auto* s : {&c.filter_parameters, &c.classifier_model}) {
    if (s->present) Check(Inside(s->data, s->size, blob, size));
  }
  Check(c.has_filter_params == c.filter_parameters.present);
  if (c.has_filter_params) {
    Check(c.filter_param_count >= 1);
    Check(c.filter_parameters.size == 4u + 4u * c.filter_param_count);
    for (uint16_t i = 0; i < trimlab::kTrimBlobFilterParamCount; ++i) {
      Check(trimlab::TrimBlobFilterParamValueOk(
          i, c.filter_params.*(trimlab::kTrimBlobFilterParamMembers<float>[i])));
    }
  }
  // Write the decoded sections again: the reader must accept the result and decode the same.
  TrimBlobWriter w(g_copy, sizeof(g_copy));
  const trimlab::SensorTrim<float>* trims[3] = {&c.trims.accelerometer, &c.trims.gyroscope,
                                                &c.trims.magnetometer};
  const uint16_t ids[3] = {trimlab::kTrimBlobAccelerometer, trimlab::kTrimBlobGyroscope,
                           trimlab::kTrimBlobMagnetometer};
  if (c.has_identity) Check(w.AddIdentity(c.identity));
  for (int i = 0; i < 3; ++i) {
    if (trims[i]->present) Check(w.AddSensor(ids[i], *trims[i]));
  }
  if (c.has_filter_params) Check(w.AddFilterParams(c.filter_params));
  const size_t n = w.Finish();
  Check(n > 0);
  TrimBlobContents again;
  Check(trimlab::ReadTrimBlob(g_copy, n, &again) == TrimBlobError::kOk);
  for (int i = 0; i < 3; ++i) {
    const trimlab::SensorTrim<float>* b[3] = {&again.trims.accelerometer, &again.trims.gyroscope,
                                              &again.trims.magnetometer};
    Check(SameTrim(*trims[i], *b[i]));
  }
  Check(again.has_filter_params == c.has_filter_params);
  if (c.has_filter_params) {
    Check(again.filter_param_count == trimlab::kTrimBlobFilterParamCount);
    for (uint16_t i = 0; i < trimlab::kTrimBlobFilterParamCount; ++i) {
      const auto member = trimlab::kTrimBlobFilterParamMembers<float>[i];
      Check(SameBits(again.filter_params.*member, c.filter_params.*member));
    }
  }
  Check(again.has_identity == c.has_identity);
  if (c.has_identity) {
    Check(again.identity.created_unix_s == c.identity.created_unix_s);
    Check(again.identity.trim_id == c.identity.trim_id);
    Check(again.identity.device_id_size == c.identity.device_id_size);
    Check(std::memcmp(again.identity.device_id, c.identity.device_id,
                      c.identity.device_id_size) == 0);
  }
  // Applying an accepted trim never traps (values are finite; the result may overflow to inf).
  const Eigen::Vector3f raw(1.0f, -2.0f, 3.0f);
  volatile float sink = c.trims.magnetometer.Apply(raw, 20.0f).sum();
  (void)sink;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0 || size - 1 > kMaxBlob) return 0;
  const bool repair = (data[0] & 1) != 0;
  const size_t n = size - 1;
  std::memcpy(g_blob, data + 1, n);
  if (repair && n >= trimlab::kTrimBlobMinSize) {
    using trimlab::blob_detail::StoreU32;
    StoreU32(g_blob + 8, static_cast<uint32_t>((n - trimlab::kTrimBlobMinSize) & ~size_t{3}));
    const size_t crc_at = trimlab::kTrimBlobHeaderSize + ((n - trimlab::kTrimBlobMinSize) & ~size_t{3});
    StoreU32(g_blob + crc_at, trimlab::Crc32(g_blob, crc_at));
    const size_t used = crc_at + 4;
    TrimBlobContents c;
    if (trimlab::ReadTrimBlob(g_blob, used, &c) == TrimBlobError::kOk) CheckAccepted(g_blob, used, c);
    return 0;
  }
  TrimBlobContents c;
  if (trimlab::ReadTrimBlob(g_blob, n, &c) == TrimBlobError::kOk) CheckAccepted(g_blob, n, c);
  return 0;
}

#ifdef TRIM_BLOB_FUZZ_SEEDS
#include <cstdio>
#include <string>

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s DIR\n", argv[0]);
    return 2;
  }
  trimlab::SensorTrim<float> t;
  t.present = true;
  t.matrix << 1.02f, 0.01f, -0.02f, 0.01f, 0.97f, 0.03f, -0.02f, 0.03f, 1.01f;
  t.offset = Eigen::Vector3f(12.0f, -30.5f, 4.25f);
  trimlab::TrimBlobIdentity id;
  id.device_id = "imu-board-07";
  id.device_id_size = 12;
  id.serial = "SN0042";
  id.serial_size = 6;
  id.created_unix_s = 1714566896;
  id.trim_id = 0x12345678u;
  for (int seed = 0; seed < 5; ++seed) {
    TrimBlobWriter w(g_blob, sizeof(g_blob));
    if (seed >= 1) w.AddIdentity(id);
    w.AddSensor(trimlab::kTrimBlobMagnetometer, t);
    if (seed >= 2) {
      trimlab::SensorTrim<float> a = t;
      a.temp_order = seed == 2 ? 1 : 2;
      a.temp_ref = 25.0f;
      a.temp_coeffs.setConstant(0.001f);
      w.AddSensor(trimlab::kTrimBlobAccelerometer, a);
      w.AddSensor(trimlab::kTrimBlobGyroscope, t);
    }
    if (seed == 3) {
      const uint8_t body[5] = {1, 2, 3, 4, 5};
      w.AddFilterParams(trimlab::OrientationFilterParams<float>());
      w.AddSection(0x8001, body, 3);
    }
    if (seed == 4) {
      // An older blob's filter section: 2 parameters (count, flags, gyro_noise_density,
      // gyro_rate_noise), the rest left at the reader's defaults.
      uint8_t body[12] = {2, 0, 0, 0};
      trimlab::blob_detail::StoreU32(body + 4, trimlab::blob_detail::FloatToBits(1e-3f));
      trimlab::blob_detail::StoreU32(body + 8, trimlab::blob_detail::FloatToBits(2e-4f));
      w.AddSection(trimlab::kTrimBlobFilterParameters, body, sizeof(body));
    }
    const size_t n = w.Finish();
    for (int mode = 0; mode < 2; ++mode) {
      const std::string path = std::string(argv[1]) + "/seed" + std::to_string(seed) + "_" +
                               std::to_string(mode);
      FILE* f = std::fopen(path.c_str(), "wb");
      if (f == nullptr) return 1;
      const uint8_t prefix = static_cast<uint8_t>(mode);
      std::fwrite(&prefix, 1, 1, f);
      std::fwrite(g_blob, 1, n, f);
      std::fclose(f);
    }
  }
  return 0;
}
#endif
