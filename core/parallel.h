// surfront::parallelFor: tbb::parallel_for, made visible to ThreadSanitizer.
//
// Debian's libtbb is not built with -fsanitize=thread, so TSan cannot see the synchronisation with
// which TBB hands a task to a worker and joins it: every write the calling thread made before a
// parallel loop looks unordered with the workers' reads of it, and every write a worker made looks
// unordered with the caller's reads after the loop. Under TSan this wrapper states exactly the ordering
// TBB guarantees: the caller releases a fork token before the loop, each body acquires it on entry and
// releases a join token on exit, and the caller acquires the join token after the loop. Races between
// two bodies of the same loop get no ordering from it and are still reported. Without TSan it is
// tbb::parallel_for itself (no extra code).
#pragma once

#include <exception>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#if defined(__SANITIZE_THREAD__)
#define SURFRONT_TSAN_ANNOTATIONS 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define SURFRONT_TSAN_ANNOTATIONS 1
#endif
#endif

#ifdef SURFRONT_TSAN_ANNOTATIONS
extern "C" void __tsan_acquire(void* addr);
extern "C" void __tsan_release(void* addr);
#endif

namespace surfront {

#ifdef SURFRONT_TSAN_ANNOTATIONS
namespace detail {

// The fork and join tokens of one parallel loop (their addresses are TSan's synchronisation objects).
struct TsanLoopTokens {
  char fork = 0;
  char join = 0;
};

// Releases the join token when it goes out of scope, so a body that throws releases it too.
struct TsanJoinRelease {
  TsanLoopTokens& tokens;
  ~TsanJoinRelease() { __tsan_release(&tokens.join); }
};

// A named type rather than a lambda: TSan's symbolizer does not demangle the frames of a lambda
// inside a function with a deduced return type once the body's own type is a nested lambda, and the
// suppressions match demangled names only.
template <class Body>
struct TsanBody {
  TsanLoopTokens* tokens;
  const Body* body;
  template <class Arg>
  void operator()(const Arg& arg) const {
    __tsan_acquire(&tokens->fork);
    const TsanJoinRelease release{*tokens};
    (*body)(arg);
  }
};

template <class Body>
TsanBody<Body> tsanBody(TsanLoopTokens& tokens, const Body& body) {
  return TsanBody<Body>{&tokens, &body};
}

}  // namespace detail
#endif

// tbb::parallel_for(range, body) with TBB's default partitioner.
template <class Range, class Body>
void parallelFor(const Range& range, const Body& body) {
#ifdef SURFRONT_TSAN_ANNOTATIONS
  detail::TsanLoopTokens tokens;
  __tsan_release(&tokens.fork);
  // A body's exception reaches the caller after every task of the loop has finished (TBB cancels the
  // loop and waits for the running bodies), so the join holds on that path too.
  try {
    tbb::parallel_for(range, detail::tsanBody(tokens, body));
  } catch (...) {
    __tsan_acquire(&tokens.join);
    throw;
  }
  __tsan_acquire(&tokens.join);
#else
  tbb::parallel_for(range, body);
#endif
}

// body(begin, end) over [0, n) in ranges of about `grain` items, in parallel, when `threaded` and n
// is more than one grain; otherwise once over all of [0, n) on the calling thread (not at all when n
// is 0).
template <class Body>
void forRanges(std::size_t n, std::size_t grain, bool threaded, const Body& body) {
  if (!threaded || n <= grain) {
    if (n > 0) body(std::size_t{0}, n);
    return;
  }
  parallelFor(tbb::blocked_range<std::size_t>(0, n, grain),
              [&](const tbb::blocked_range<std::size_t>& r) { body(r.begin(), r.end()); });
}

// tbb::parallel_for(first, last, f): f(i) for every i in [first, last).
template <class Index, class Function>
void parallelFor(Index first, Index last, const Function& f) {
#ifdef SURFRONT_TSAN_ANNOTATIONS
  // Through the range overload (the same split: grain 1, TBB's default partitioner). TBB's index
  // overload hands its tasks a reference to the body on this thread's stack, which a worker reads
  // before it can acquire the fork token; the range overload copies the body into its tasks, and
  // that copy is TBB's own bookkeeping (.ci/tsan.supp).
  if (first < last) {
    parallelFor(tbb::blocked_range<Index>(first, last, 1), [&f](const tbb::blocked_range<Index>& r) {
      for (Index i = r.begin(); i != r.end(); ++i) f(i);
    });
  }
#else
  tbb::parallel_for(first, last, f);
#endif
}

// f() and g() at the same time (two tasks of one parallel loop) when `threaded`, else f() then
// g(). Both always run to their end: an exception from either is caught and rethrown once both have
// finished (f's first). Letting it reach TBB would cancel the other's nested parallel loops, which then return as
// if they had finished, and the other would go on with half its results.
template <class F, class G>
void invokeBoth(bool threaded, const F& f, const G& g) {
  std::exception_ptr error_f, error_g;
  const auto run_f = [&] {
    try {
      f();
    } catch (...) {
      error_f = std::current_exception();
    }
  };
  const auto run_g = [&] {
    try {
      g();
    } catch (...) {
      error_g = std::current_exception();
    }
  };
  if (threaded) {
    // A loop of two rather than tbb::parallel_invoke: parallelFor's fork and join are what TSan is
    // told about (and what .ci/tsan.supp knows of TBB's own bookkeeping).
    parallelFor(tbb::blocked_range<int>(0, 2, 1), [&](const tbb::blocked_range<int>& r) {
      for (int i = r.begin(); i != r.end(); ++i) i == 0 ? run_f() : run_g();
    });
  } else {
    run_f();
    run_g();
  }
  if (error_f) std::rethrow_exception(error_f);
  if (error_g) std::rethrow_exception(error_g);
}

}  // namespace surfront
