// scripts/tsan's check of itself: a race inside a surfront::parallelFor loop must still be reported
// with .ci/tsan.supp loaded, so that neither parallelFor's annotations nor a suppression hide the
// races the TSan run is there to find. Built only in a ThreadSanitizer tree (tests/CMakeLists.txt);
// scripts/tsan runs it and requires a report naming this file. Not a CTest test: it races on purpose.
#include <chrono>
#include <cstdio>
#include <thread>

#include <tbb/global_control.h>

#include <surfront/core/parallel.h>

namespace {

int shared_count = 0;  // written by every loop body without synchronisation: the race

}  // namespace

int main() {
  const tbb::global_control threads(tbb::global_control::max_allowed_parallelism, 2);
  int before = 1;  // written before the loop and read in it: ordered by parallelFor, no report
  surfront::parallelFor(tbb::blocked_range<int>(0, 64, 1), [&](const tbb::blocked_range<int>& r) {
    // Slow bodies, so that both threads take some.
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    for (int i = r.begin(); i != r.end(); ++i) shared_count += before;
  });
  std::printf("tsan_canary: %d\n", shared_count);
  return 0;
}
