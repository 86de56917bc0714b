// Wall time of the steps a stage reports (Pipeline, planner, mapper, mission, renderer).
#pragma once

#include <chrono>

namespace surfront {

// Milliseconds of steady-clock time since t0.
inline double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace surfront
