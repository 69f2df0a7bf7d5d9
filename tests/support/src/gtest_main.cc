// The main of every ngarig test binary: prints the seed so failures can be replayed, and runs
// the registered post-test checks (leaks of shared resources) after every test.
#include <gtest/gtest.h>

#include <iostream>

#include "ngarig/test/support.h"

namespace {

class PostTestCheckListener : public ::testing::EmptyTestEventListener {
 public:
  void OnTestEnd(const ::testing::TestInfo& info) override {
    const std::string failures = ngarig::test::RunPostTestChecks();
    if (!failures.empty()) {
      std::cerr << "[ngarig::test] POST-TEST CHECK FAILED after " << info.test_suite_name() << "." << info.name()
                << ":\n" << failures;
      failed_ = true;
    }
  }
  bool failed() const { return failed_; }

 private:
  bool failed_ = false;
};

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  std::cout << "[ngarig::test] seed " << ngarig::test::Seed() << " (set NGARIG_TEST_SEED to change)\n";
  auto* listener = new PostTestCheckListener;  // owned by gtest
  ::testing::UnitTest::GetInstance()->listeners().Append(listener);
  const int rc = RUN_ALL_TESTS();
  return rc != 0 ? rc : (listener->failed() ? 1 : 0);
}
