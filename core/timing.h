// Wall time of the steps a stage reports (Pipeline, planner, mapper, mission, renderer).
#pragma once

#include <chrono>

namespace surfront {

// Milliseconds of steady-clock time from t0 to t1 (negative when t1 is before t0).
[[nodiscard]] inline double msBetween(std::chrono::steady_clock::time_point t0,
                                      std::chrono::steady_clock::time_point t1) {
  return std::chrono::duration<double, std::milli>(t1 - t0).count();
}

// Milliseconds of steady-clock time since t0.
[[nodiscard]] inline double msSince(std::chrono::steady_clock::time_point t0) {
  return msBetween(t0, std::chrono::steady_clock::now());
}

// Seconds of steady-clock time since t0 (the wall times in seconds that summaries report).
[[nodiscard]] inline double secondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace surfront
