// The target lifecycle (planner/target_lifecycle.h): when a frontier target that views were chosen
// for is given up, and when it is forgotten instead. Hand-made targets and a hand-made store whose
// cells the test makes known between the calls, as the mapping of a mission would.
#include <surfront/planner/target_lifecycle.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <surfront/core/error.h>
#include <surfront/map/voxel_store.h>

namespace surfront {
namespace {

using Vec = Eigen::Vector3d;

// Every test sets the parameters it depends on, whatever the defaults become.
LifecycleParams params(int max_attempts = 2, double radius_m = 0.3, double revealed_fraction = 0.5) {
  LifecycleParams p;
  p.max_attempts = max_attempts;
  p.radius_m = radius_m;
  p.revealed_fraction = revealed_fraction;
  return p;
}

// The four cells a view was predicted to see beyond a target, Unknown in `store` until a test makes
// them known.
std::vector<Index3> fourCells() { return {Index3(10, 0, 0), Index3(11, 0, 0), Index3(12, 0, 0), Index3(13, 0, 0)}; }

TargetAttempt attempt(const Vec& p, std::vector<Index3> cells = fourCells()) {
  TargetAttempt a;
  a.p = p;
  a.cells = std::move(cells);
  return a;
}

std::vector<std::int64_t> none(std::size_t n) { return std::vector<std::int64_t>(n, -1); }

// k = max_attempts views chosen for a target that stays a frontier (a current target within
// radius_m, its cells still Unknown) give it up: the site keeps its id, its attempts, the steps of
// the views and the step it was given up at; from then on update() names the site for the targets
// near it and -1 for the others, with no further attempt, and the site outlives its targets.
// Guards: an off-by-one in the count (given up one view early or late, checked for max_attempts 2
// and 3), the wrong step recorded, update() not returning the site (or returning it for far targets),
// and the site not following the target as it drifts (each step's target within radius_m of the
// last, but the third 0.4 m from the first).
TEST(TargetLifecycle, TargetThatStaysAFrontierIsGivenUpAfterMaxAttempts) {
  for (const int k : {2, 3}) {
    SCOPED_TRACE("max_attempts " + std::to_string(k));
    const VoxelStore store(0.1);  // every cell Unknown: no attempt reveals anything
    TargetLifecycle life(params(k));
    const Vec far(5.0, 5.0, 0.5);
    Vec p(1.0, 0.0, 0.5);
    EXPECT_EQ(life.update({p, far}, store, 0), none(2));
    int step = 0;
    for (int a = 0; a < k; ++a) {
      life.attempted({attempt(p)}, step);
      ++step;
      p += Vec(0.2, 0.0, 0.0);  // the frontier moved a little: still the same target
      const std::vector<std::int64_t> got = life.update({far, p}, store, step);
      ASSERT_EQ(life.sites().size(), 1U);
      const TargetSite& s = life.sites()[0];
      EXPECT_EQ(s.id, 0U);
      EXPECT_EQ(s.attempts, a + 1);
      if (a + 1 < k) {
        EXPECT_FALSE(s.unresolvable) << "after " << a + 1 << " attempts";
        EXPECT_EQ(s.marked_step, -1);
        EXPECT_EQ(got, none(2));
      } else {
        EXPECT_TRUE(s.unresolvable);
        EXPECT_EQ(s.marked_step, step);
        EXPECT_EQ(got, (std::vector<std::int64_t>{-1, 0}));
      }
    }
    const TargetSite& s = life.sites()[0];
    std::vector<int> steps;
    for (int a = 0; a < k; ++a) steps.push_back(a);
    EXPECT_EQ(s.steps, steps);
    EXPECT_EQ(s.p, p);  // where its target was last seen
    ASSERT_NE(life.site(0), nullptr);
    EXPECT_EQ(life.site(0)->attempts, k);
    EXPECT_EQ(life.site(1), nullptr);
    const std::string why = life.reason(s);
    EXPECT_NE(why.find(std::to_string(k) + " views"), std::string::npos) << why;
    EXPECT_NE(why.find(k == 2 ? "steps 0, 1)" : "steps 0, 1, 2)"), std::string::npos) << why;

    // Later decisions: targets within radius_m of the site belong to it, others do not.
    const std::vector<std::int64_t> later =
        life.update({p + Vec(0.29, 0, 0), p + Vec(0, 0.31, 0), far, p}, store, step + 1);
    EXPECT_EQ(later, (std::vector<std::int64_t>{0, -1, -1, 0}));
    // A given-up site stays when its targets are gone, and more attempts there change nothing.
    EXPECT_EQ(life.update({}, store, step + 2), none(0));
    life.attempted({attempt(p)}, step + 2);
    EXPECT_EQ(life.update({p}, store, step + 3), (std::vector<std::int64_t>{0}));
    ASSERT_EQ(life.sites().size(), 1U);
    EXPECT_EQ(life.sites()[0].attempts, k);
    EXPECT_EQ(life.sites()[0].marked_step, step);
  }
}

// An attempt whose view revealed at least revealed_fraction of its cells (known in the store at the
// next update) made progress: it is no failure, and the site it counted towards is forgotten, so the
// count starts over (the site after it is a new one, with the next id). Below the fraction it is a
// failure. Guards: ignoring the cells (every attempt a failure), comparing with > instead of >= (2 of 4
// known is exactly 0.5), and a revealed attempt leaving the site's count as it was.
TEST(TargetLifecycle, AttemptThatRevealedItsCellsIsProgressAndForgetsTheSite) {
  VoxelStore store(0.1);
  TargetLifecycle life(params(2, 0.3, 0.5));
  const Vec p(1.0, 0.0, 0.5);
  const std::vector<Index3> cells = fourCells();
  (void)life.update({p}, store, 0);
  life.attempted({attempt(p, cells)}, 0);
  // One of four cells known: below the fraction, a failure.
  store.setState(cells[0], VoxelState::kFree);
  EXPECT_EQ(life.update({p}, store, 1), none(1));
  ASSERT_EQ(life.sites().size(), 1U);
  EXPECT_EQ(life.sites()[0].attempts, 1);
  EXPECT_EQ(life.sites()[0].id, 0U);
  // Two of four known (one occupied: any known state counts): exactly the fraction, progress.
  life.attempted({attempt(p, cells)}, 1);
  store.setState(cells[3], VoxelState::kOccupied);
  EXPECT_EQ(life.update({p}, store, 2), none(1));
  EXPECT_TRUE(life.sites().empty()) << "a revealed attempt forgets its site";
  // The same cells stay half known: later attempts with them keep making progress, never a failure.
  for (int step = 2; step < 6; ++step) {
    life.attempted({attempt(p, cells)}, step);
    EXPECT_EQ(life.update({p}, store, step + 1), none(1));
    EXPECT_TRUE(life.sites().empty());
  }
  // New cells, all Unknown: the count starts from zero at a new site.
  const std::vector<Index3> fresh{Index3(20, 0, 0), Index3(21, 0, 0)};
  life.attempted({attempt(p, fresh)}, 6);
  (void)life.update({p}, store, 7);
  ASSERT_EQ(life.sites().size(), 1U);
  EXPECT_EQ(life.sites()[0].id, 1U);
  EXPECT_EQ(life.sites()[0].attempts, 1);
  EXPECT_FALSE(life.sites()[0].unresolvable);
  EXPECT_EQ(life.sites()[0].steps, std::vector<int>{6});

  // revealed_fraction 1: every cell must be known; 0: every attempt with cells is progress.
  TargetLifecycle strict(params(1, 0.3, 1.0));
  strict.attempted({attempt(p, {cells[0], cells[3], Index3(30, 0, 0)})}, 0);  // 2 of 3 known
  EXPECT_EQ(strict.update({p}, store, 1), (std::vector<std::int64_t>{0}));
  TargetLifecycle lax(params(1, 0.3, 0.0));
  lax.attempted({attempt(p, {Index3(30, 0, 0)})}, 0);  // none known, and still progress
  EXPECT_EQ(lax.update({p}, store, 1), none(1));
  EXPECT_TRUE(lax.sites().empty());
}

// A target that is gone at the next decision (no current target within radius_m of it) was
// resolved: no failure, and its site is forgotten. Guards: counting a vanished target as a failure,
// and keeping the count of a site whose target went away and came back.
TEST(TargetLifecycle, TargetThatDisappearsIsForgotten) {
  const VoxelStore store(0.1);
  TargetLifecycle life(params(2, 0.3, 0.5));
  const Vec p(1.0, 0.0, 0.5), elsewhere(1.0, 0.35, 0.5);  // 0.35 m away: another target
  life.attempted({attempt(p)}, 0);
  EXPECT_EQ(life.update({}, store, 1), none(0));
  EXPECT_TRUE(life.sites().empty()) << "no current target at all";
  life.attempted({attempt(p)}, 1);
  EXPECT_EQ(life.update({elsewhere}, store, 2), none(1));
  EXPECT_TRUE(life.sites().empty()) << "the nearest current target is beyond radius_m";
  // One failure, then the target disappears: the site goes, and a failure after it starts over.
  life.attempted({attempt(p)}, 2);
  (void)life.update({p}, store, 3);
  ASSERT_EQ(life.sites().size(), 1U);
  EXPECT_EQ(life.sites()[0].attempts, 1);
  life.attempted({attempt(p)}, 3);
  (void)life.update({elsewhere}, store, 4);
  EXPECT_TRUE(life.sites().empty());
  life.attempted({attempt(p)}, 4);
  (void)life.update({p}, store, 5);
  ASSERT_EQ(life.sites().size(), 1U);
  EXPECT_EQ(life.sites()[0].attempts, 1) << "a target that went away starts over";
  EXPECT_FALSE(life.sites()[0].unresolvable);
  // The radius is inclusive: a current target exactly 0.25 m away (a binary fraction, no rounding)
  // is the same target when radius_m is 0.25.
  TargetLifecycle exact(params(1, 0.25, 0.5));
  exact.attempted({attempt(Vec(1.0, 0.0, 0.5))}, 0);
  EXPECT_EQ(exact.update({Vec(1.25, 0.0, 0.5)}, store, 1), (std::vector<std::int64_t>{0}));
}

// Attempts without cells (a gain that predicts no cells, as Eq. 1's and the baseline's do not) can
// only fail by the "stays a frontier" rule: a target still there is a failure, one gone is forgotten.
// Guards: an empty cell list read as "everything revealed" (0 >= fraction * 0), which would never give
// such a target up, and an empty list read as a failure even after its target went away.
TEST(TargetLifecycle, AttemptsWithoutCellsCountOnlyByTheFrontierRule) {
  VoxelStore store(0.1);
  store.fillBox(Index3(-20, -20, -20), Index3(20, 20, 20), VoxelState::kFree);  // all known: no help either
  TargetLifecycle life(params(2, 0.3, 0.5));
  const Vec p(1.0, 0.0, 0.5), q(-1.0, 0.0, 0.5);
  life.attempted({attempt(p, {}), attempt(q, {})}, 0);
  EXPECT_EQ(life.update({p, q}, store, 1), none(2));
  ASSERT_EQ(life.sites().size(), 2U);
  EXPECT_EQ(life.sites()[0].attempts, 1);
  EXPECT_EQ(life.sites()[1].attempts, 1);
  // p stays, q disappears.
  life.attempted({attempt(p, {}), attempt(q, {})}, 1);
  EXPECT_EQ(life.update({p}, store, 2), (std::vector<std::int64_t>{0}));
  ASSERT_EQ(life.sites().size(), 1U);
  EXPECT_EQ(life.sites()[0].id, 0U);
  EXPECT_TRUE(life.sites()[0].unresolvable);
  EXPECT_EQ(life.sites()[0].steps, (std::vector<int>{0, 1}));
}

// Bad parameters are errors naming the parameter, from validate() and from the constructor.
// Guards: a check left out, or a message naming another parameter.
TEST(TargetLifecycle, BadParametersAreErrorsNamingTheParameter) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  struct Case {
    LifecycleParams p;
    const char* name;
  };
  const std::vector<Case> cases = {
      {params(0), "lifecycle.max_attempts"},         {params(-3), "lifecycle.max_attempts"},
      {params(2, 0.0), "lifecycle.radius_m"},        {params(2, -1.0), "lifecycle.radius_m"},
      {params(2, nan), "lifecycle.radius_m"},        {params(2, 1e3), "lifecycle.radius_m"},
      {params(2, 0.3, -0.1), "lifecycle.revealed_fraction"}, {params(2, 0.3, 1.5), "lifecycle.revealed_fraction"},
      {params(2, 0.3, nan), "lifecycle.revealed_fraction"},
  };
  for (const Case& c : cases) {
    try {
      c.p.validate();
      ADD_FAILURE() << "no error for " << c.name;
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find(c.name), std::string::npos) << e.what();
    }
    EXPECT_THROW(TargetLifecycle{c.p}, ParameterError) << c.name;
  }
  EXPECT_NO_THROW(params(1, 100.0, 0.0).validate());
  EXPECT_NO_THROW(params(1, 1e-3, 1.0).validate());
}

}  // namespace
}  // namespace surfront
