#include <surfront/io/ray_file.h>

#include <charconv>
#include <cmath>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>

namespace surfront {

std::vector<RayQuery> parseRays(std::string_view text, const std::string& path) {
  std::vector<RayQuery> rays;
  std::size_t line_no = 0;
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t eol = text.find('\n', pos);
    if (eol == std::string::npos) eol = text.size();
    std::string_view line = text.substr(pos, eol - pos);
    pos = eol + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    const std::size_t first = line.find_first_not_of(" \t");
    if (first == std::string_view::npos || line[first] == '#') continue;
    double v[7];
    int n = 0;
    const char* p = line.data();
    const char* end = line.data() + line.size();
    for (;;) {
      while (p < end && (*p == ' ' || *p == '\t')) ++p;
      if (p == end) break;
      const char* token = p;
      while (p < end && *p != ' ' && *p != '\t') ++p;
      if (n == 7) {
        throw IoError(path, "line " + std::to_string(line_no) +
                                ": more than 7 numbers (expected 'ox oy oz dx dy dz max_range')");
      }
      // from_chars does not take a leading '+'; accept it as strtod would.
      const char* num = (*token == '+' && p - token > 1) ? token + 1 : token;
      const auto [ptr, ec] = std::from_chars(num, p, v[n]);
      if (ec != std::errc() || ptr != p || !std::isfinite(v[n])) {
        throw IoError(path, "line " + std::to_string(line_no) + ": '" +
                                std::string(token, static_cast<std::size_t>(p - token)) +
                                "' is not a finite number");
      }
      ++n;
    }
    if (n != 7) {
      throw IoError(path, "line " + std::to_string(line_no) + ": " + std::to_string(n) +
                              " numbers, expected 7 ('ox oy oz dx dy dz max_range')");
    }
    RayQuery q;
    q.origin = Eigen::Vector3d(v[0], v[1], v[2]).cast<float>();
    q.direction = Eigen::Vector3d(v[3], v[4], v[5]).cast<float>();
    if (!q.origin.allFinite() || !q.direction.allFinite()) {
      throw IoError(path, "line " + std::to_string(line_no) + ": coordinates overflow float");
    }
    q.max_range = v[6];
    rays.push_back(q);
  }
  return rays;
}

std::vector<RayQuery> readRayFile(const std::string& path) { return parseRays(readFile(path), path); }

}  // namespace surfront
