#include "ngarig/acquisition/scan_options.h"

#include <gtest/gtest.h>

namespace ngarig::acq {
namespace {

TEST(ScanOptions, DefaultsAreThePapersTwentyViews) {
  ScanOptions o;
  o.out_dir = "/tmp/x";
  EXPECT_EQ(o.steps, 20);
  EXPECT_DOUBLE_EQ(o.step_deg, 18.0);
  EXPECT_NO_THROW(o.Check());
}

TEST(ScanOptions, CheckRejectsEachBadValueByName) {
  struct Case {
    const char* field;
    void (*mutate)(ScanOptions&);
  };
  const Case cases[] = {
      {"steps", [](ScanOptions& o) { o.steps = 0; }},
      {"step_deg", [](ScanOptions& o) { o.step_deg = -1; }},
      {"revolution", [](ScanOptions& o) { o.step_deg = 30; }},
      {"extra_settle_ms", [](ScanOptions& o) { o.extra_settle_ms = -5; }},
      {"flush_frames", [](ScanOptions& o) { o.flush_frames = -1; }},
      {"capture_retries", [](ScanOptions& o) { o.capture_retries = 1000; }},
      {"move_timeout_s", [](ScanOptions& o) { o.move_timeout_s = 0; }},
      {"out_dir", [](ScanOptions& o) { o.out_dir.clear(); }},
  };
  for (const Case& c : cases) {
    ScanOptions o;
    o.out_dir = "/tmp/x";
    c.mutate(o);
    try {
      o.Check();
      ADD_FAILURE() << "accepted a bad " << c.field;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace ngarig::acq
