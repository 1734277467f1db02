// The bridge's tiny test harness: CHECK counts failed conditions, run_tests prints one line a test.
#pragma once

#include <functional>
#include <iostream>
#include <utility>
#include <vector>

namespace cheetah_bridge_test {

inline int failures = 0;

inline int run_tests(const std::vector<std::pair<const char*, std::function<void()>>>& tests) {
  for (const auto& [name, test] : tests) {
    const int before = failures;
    test();
    std::cout << (failures == before ? "ok   " : "FAIL ") << name << '\n';
  }
  std::cout << (failures ? "FAILED: " : "passed: ") << failures << " failed checks\n";
  return failures ? 1 : 0;
}

}  // namespace cheetah_bridge_test

#define CHECK(condition)                                                                  \
  do {                                                                                    \
    if (!(condition)) {                                                                   \
      ++cheetah_bridge_test::failures;                                                    \
      std::cerr << __FILE__ << ":" << __LINE__ << ": check failed: " #condition << '\n'; \
    }                                                                                     \
  } while (0)
