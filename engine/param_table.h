// Named, unit-carrying, range-checked parameters, as `--set name=value` sets them (the surface
// frontier pipeline's and the next-best-view planner's). A value out of range is an error naming the
// parameter, never clamped.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "error.h"

namespace surfront {

template <class Params>
struct ParamSpec {
  std::string name;    // e.g. "edges.kappa"
  std::string unit;    // "m", "rad", "voxels", "count", "bool", "1"
  std::string reason;  // one line: why the default
  double min = 0.0;    // inclusive range
  double max = 0.0;
  bool integer = false;
  std::function<double(const Params&)> get;
  std::function<void(Params&, double)> set;
};

// Throws ParameterError naming `name` unless v is finite, whole when `integer`, and in [min, max].
void checkParamValue(const std::string& name, const std::string& unit, bool integer, double min, double max,
                     double v);

// Splits "name=value" and parses the value (a number; "true"/"false" for unit "bool"). Throws
// ParameterError naming the parameter, or the assignment when it has no '='.
struct ParamAssignment {
  std::string name;
  std::string text;
};
[[nodiscard]] ParamAssignment splitParamAssignment(const std::string& assignment);
[[nodiscard]] double parseParamValue(const std::string& name, const std::string& unit, const std::string& text);

template <class Params>
void checkParam(const ParamSpec<Params>& p, double v) {
  checkParamValue(p.name, p.unit, p.integer, p.min, p.max, v);
}

// Applies "name=value" from `table`; `list_hint` is the command that lists the names.
template <class Params>
void applyParam(const std::vector<ParamSpec<Params>>& table, Params& params, const std::string& assignment,
                const std::string& list_hint) {
  const ParamAssignment a = splitParamAssignment(assignment);
  for (const ParamSpec<Params>& p : table) {
    if (p.name != a.name) continue;
    const double v = parseParamValue(p.name, p.unit, a.text);
    checkParam(p, v);
    p.set(params, v);
    return;
  }
  throw ParameterError("unknown parameter '" + a.name + "' (run '" + list_hint + "')");
}

// Checks every parameter of `params` against its range.
template <class Params>
void checkAllParams(const std::vector<ParamSpec<Params>>& table, const Params& params) {
  for (const ParamSpec<Params>& p : table) checkParam(p, p.get(params));
}

}  // namespace surfront
