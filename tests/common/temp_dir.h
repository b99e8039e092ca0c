// Every test owns its temporary files: a directory of its own, made on first use under $TMPDIR
// (else /tmp) with mkdtemp, so tests never share a path whatever their order or -j. ctest runs
// each test in its own process (gtest_discover_tests), and the directory is one per process and
// test name. It is removed when the process ends after a passing run and kept (its path printed)
// after a failing one, for a look at what the test wrote.
#pragma once

#include <ftw.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include <gtest/gtest.h>

namespace trimlab::testing {

namespace temp_dir_internal {

inline int RemoveEntry(const char* path, const struct stat*, int, struct FTW*) {
  return std::remove(path);
}

struct Owner {
  std::string path;
  ~Owner() {
    if (path.empty()) return;
    const ::testing::UnitTest* unit = ::testing::UnitTest::GetInstance();
    if (unit != nullptr && unit->Failed()) {
      std::fprintf(stderr, "test files kept in %s\n", path.c_str());
      return;
    }
    nftw(path.c_str(), RemoveEntry, 16, FTW_DEPTH | FTW_PHYS);
  }
};

inline std::string SafeName(std::string s) {
  for (char& c : s) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9');
    if (!ok) c = '_';
  }
  return s.substr(0, 80);
}

}  // namespace temp_dir_internal

// This test's directory (absolute, no trailing slash).
inline const std::string& TestTempDir() {
  static temp_dir_internal::Owner owner;
  if (owner.path.empty()) {
    const char* base = std::getenv("TMPDIR");
    std::string name = "trimlab_test";
    if (const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info()) {
      name += "_" + temp_dir_internal::SafeName(std::string(info->test_suite_name()) + "." +
                                                info->name());
    }
    std::string tmpl = std::string(base != nullptr && *base != '\0' ? base : "/tmp") + "/" +
                       name + ".XXXXXX";
    if (mkdtemp(tmpl.data()) == nullptr) {
      ADD_FAILURE() << "cannot create a temporary directory from " << tmpl;
      std::abort();
    }
    owner.path = tmpl;
  }
  return owner.path;
}

// A path inside this test's directory.
inline std::string TempPath(const std::string& name) { return TestTempDir() + "/" + name; }

}  // namespace trimlab::testing
