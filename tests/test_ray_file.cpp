#include <gtest/gtest.h>

#include <surfront/core/error.h>
#include <surfront/io/ray_file.h>

namespace surfront {
namespace {

TEST(RayFile, ParsesRaysSkippingBlankAndCommentLines) {
  const auto rays = parseRays("# origin direction range\n\n1 2 3 0 0 1 3.5\r\n  -1.5\t+2 0 1 0 0 -1\n", "r.txt");
  ASSERT_EQ(rays.size(), 2u);
  EXPECT_EQ(rays[0].origin, Eigen::Vector3f(1, 2, 3));
  EXPECT_EQ(rays[0].direction, Eigen::Vector3f(0, 0, 1));
  EXPECT_DOUBLE_EQ(rays[0].max_range, 3.5);
  EXPECT_EQ(rays[1].origin, Eigen::Vector3f(-1.5f, 2, 0));
  EXPECT_DOUBLE_EQ(rays[1].max_range, -1);
  EXPECT_TRUE(parseRays("", "r.txt").empty());
}

TEST(RayFile, MalformedLinesNameFileAndLine) {
  auto expectError = [](const std::string& text, const std::string& what) {
    try {
      (void)parseRays(text, "rays.txt");
      FAIL() << text;
    } catch (const IoError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("rays.txt"), std::string::npos) << m;
      EXPECT_NE(m.find(what), std::string::npos) << m;
    }
  };
  expectError("1 2 3 0 0 1 1\n1 2 3 0 0 1\n", "line 2");
  expectError("1 2 3 0 0 1 1 9\n", "more than 7");
  expectError("1 2 x 0 0 1 1\n", "'x' is not a finite number");
  expectError("1 2 nan 0 0 1 1\n", "not a finite number");
  expectError("1 2 inf 0 0 1 1\n", "not a finite number");
  expectError("1 2 1e400 0 0 1 1\n", "line 1");
  expectError("1 2 1e39 0 0 1 1\n", "overflow float");
  expectError("1,2,3,0,0,1,1\n", "line 1");
}

}  // namespace
}  // namespace surfront
