// Mt19937_64 (core/mt19937_64.h) gives std::mt19937_64's sequence, and discard(n) equals n draws.
#include <surfront/core/mt19937_64.h>

#include <cstdint>
#include <random>

#include <gtest/gtest.h>

namespace surfront {
namespace {

TEST(Mt19937_64, SameSequenceAsTheStandardEngine) {
  // The standard fixes the 10000th draw of a default-seeded (5489) std::mt19937_64.
  Mt19937_64 standard_seed(5489U);
  for (int i = 1; i < 10000; ++i) (void)standard_seed();
  EXPECT_EQ(standard_seed(), 9981545732273789042ULL);
  for (const std::uint64_t seed : {0ULL, 1ULL, 2ULL, 5489ULL, 0x9E3779B97F4A7C15ULL, ~0ULL}) {
    std::mt19937_64 want(seed);
    Mt19937_64 got(seed);
    int mismatches = 0;
    for (int i = 0; i < 1'000'000; ++i) mismatches += got() != want() ? 1 : 0;
    EXPECT_EQ(mismatches, 0) << "seed " << seed;
  }
}

TEST(Mt19937_64, DiscardEqualsThatManyDraws) {
  // Across refills, at a refill's boundary, zero, and from a partly used state.
  for (const std::uint64_t n : {0ULL, 1ULL, 155ULL, 311ULL, 312ULL, 313ULL, 624ULL, 1000ULL, 200'000ULL}) {
    for (const int used : {0, 7, 311, 312}) {
      Mt19937_64 a(42), b(42);
      for (int i = 0; i < used; ++i) {
        (void)a();
        (void)b();
      }
      a.discard(n);
      for (std::uint64_t i = 0; i < n; ++i) (void)b();
      for (int i = 0; i < 700; ++i) ASSERT_EQ(a(), b()) << "n " << n << " used " << used << " draw " << i;
    }
  }
}

}  // namespace
}  // namespace surfront
