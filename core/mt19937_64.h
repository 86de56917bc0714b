// MT19937-64 (Matsumoto and Nishimura's 64-bit Mersenne Twister), the engine std::mt19937_64 names:
// the same sequence for the same seed, from any standard library, at a fraction of the cost.
//
// libstdc++'s state refill picks the twist constant with a branch on the low bit of each word, which
// is random, so about half of those branches are mispredicted; this refill has no branch. The view
// sampler draws hundreds of thousands per decision, serially (tests/test_mt19937_64.cpp compares the
// two sequences).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace surfront {

// The engine, a UniformRandomBitGenerator (usable with <random>'s distributions). Not thread-safe: one
// per thread of draws.
class Mt19937_64 {
 public:
  using result_type = std::uint64_t;

  // std::mt19937_64's seeding (the standard's initialisation by the multiplier 6364136223846793005).
  explicit Mt19937_64(std::uint64_t seed) {
    x_[0] = seed;
    for (std::size_t i = 1; i < kN; ++i) x_[i] = kF * (x_[i - 1] ^ (x_[i - 1] >> 62)) + i;
    p_ = kN;
  }

  // The next draw: the value std::mt19937_64 seeded alike would return.
  [[nodiscard]] std::uint64_t operator()() {
    if (p_ >= kN) refill();
    std::uint64_t z = x_[p_++];
    z ^= (z >> 29) & 0x5555555555555555ULL;
    z ^= (z << 17) & 0x71D67FFFEDA60000ULL;
    z ^= (z << 37) & 0xFFF7EEE000000000ULL;
    return z ^ (z >> 43);
  }

  // Skips n draws: the state as after n calls, without tempering the skipped words.
  void discard(std::uint64_t n) {
    while (n > kN - p_) {
      n -= kN - p_;
      refill();
    }
    p_ += static_cast<std::size_t>(n);
  }

  // The range of a draw: every 64-bit value.
  static constexpr result_type min() { return 0; }
  static constexpr result_type max() { return ~result_type{0}; }

 private:
  static constexpr std::size_t kN = 312, kM = 156;
  static constexpr std::uint64_t kA = 0xB5026F5AA96619E9ULL, kF = 6364136223846793005ULL;
  static constexpr std::uint64_t kUpper = ~std::uint64_t{0} << 31, kLower = ~kUpper;

  // One word of the refill: the upper bit of `hi` and the 31 lower bits of `lo`, twisted into `far`;
  // the constant applied by a mask of the low bit instead of a branch.
  static std::uint64_t twist(std::uint64_t hi, std::uint64_t lo, std::uint64_t far) {
    const std::uint64_t y = (hi & kUpper) | (lo & kLower);
    return far ^ (y >> 1) ^ ((std::uint64_t{0} - (y & 1U)) & kA);
  }

  void refill() {
    std::size_t i = 0;
    for (; i < kN - kM; ++i) x_[i] = twist(x_[i], x_[i + 1], x_[i + kM]);
    for (; i < kN - 1; ++i) x_[i] = twist(x_[i], x_[i + 1], x_[i + kM - kN]);
    x_[kN - 1] = twist(x_[kN - 1], x_[0], x_[kM - 1]);
    p_ = 0;
  }

  std::array<std::uint64_t, kN> x_{};
  std::size_t p_ = kN;
};

}  // namespace surfront
