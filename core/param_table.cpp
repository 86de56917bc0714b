#include <surfront/core/param_table.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>

namespace surfront {

std::string formatValue(double v) {
  std::ostringstream s;
  s.precision(10);
  s << v;
  return s.str();
}

std::string paramText(double v, const std::vector<std::string>& choices) {
  const auto i = static_cast<std::size_t>(v);
  if (!choices.empty() && v >= 0 && static_cast<double>(i) == v && i < choices.size()) return choices[i];
  return formatValue(v);
}

std::string formatRange(double min, double max) {
  char text[64];
  std::snprintf(text, sizeof text, "[%g, %g]", min, max);
  return text;
}

void checkParamValue(const std::string& name, const std::string& unit, bool integer, double min, double max,
                     double v) {
  if (!std::isfinite(v)) throw ParameterError(name + ": must be a finite number, got " + formatValue(v));
  // "1" is the unit of dimensionless parameters: not printed after a value.
  const std::string with_unit = unit == "1" ? "" : " " + unit;
  if (integer && v != std::floor(v)) {
    throw ParameterError(name + ": must be a whole number" + (unit == "1" ? "" : " of " + unit) + ", got " +
                         formatValue(v));
  }
  if (v < min || v > max) {
    throw ParameterError(name + ": " + formatValue(v) + with_unit + " is out of range " + formatRange(min, max));
  }
}

ParamAssignment splitParamAssignment(const std::string& assignment) {
  const std::size_t eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw ParameterError("--set expects name=value, got '" + assignment + "'");
  }
  return {assignment.substr(0, eq), assignment.substr(eq + 1)};
}

double parseParamValue(const std::string& name, const std::string& unit, const std::string& text,
                       const std::vector<std::string>& choices) {
  if (!choices.empty()) {
    std::string names;
    for (std::size_t i = 0; i < choices.size(); ++i) {
      if (choices[i] == text) return static_cast<double>(i);
      names += (i == 0 ? "" : "|") + choices[i];
    }
    throw ParameterError(name + ": expected one of " + names + ", got '" + text + "'");
  }
  if (unit == "bool" && (text == "true" || text == "false")) return text == "true" ? 1.0 : 0.0;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end == text.c_str() || *end != '\0') {
    throw ParameterError(name + ": expected a number in " + unit + ", got '" + text + "'");
  }
  return v;
}

}  // namespace surfront
