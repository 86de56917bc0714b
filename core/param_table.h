// Named, unit-carrying, range-checked parameters, as `--set name=value` sets them (the surface
// frontier pipeline's and the next-best-view planner's). A value out of range is an error naming the
// parameter, never clamped.
#pragma once

#include <functional>
#include <string>
#include <type_traits>
#include <vector>

#include <surfront/core/error.h>

namespace surfront {

// One named parameter of a Params struct: how `--set` and --list-params name it, its unit, inclusive
// range and the reason for its default, and how to read and write it in a Params.
template <class Params>
struct ParamSpec {
  std::string name;    // e.g. "edges.kappa"
  std::string unit;    // "m", "rad", "voxels", "count", "bool", "1"
  std::string reason;  // one line: why the default
  double min = 0.0;    // inclusive range
  double max = 0.0;
  bool integer = false;
  // A parameter that takes one of these names (unit "choice"); its value is the name's index.
  std::vector<std::string> choices;
  std::function<double(const Params&)> get;
  std::function<void(Params&, double)> set;
};

// A parameter value as the error messages and --list-params print it (10 significant digits).
std::string formatValue(double v);
// A parameter's range as the error messages and --list-params print it: "[min, max]", 6 significant
// digits (an open bound such as 1 - 1e-9 reads 1).
std::string formatRange(double min, double max);

// Throws ParameterError naming `name` unless v is finite, whole when `integer`, and in [min, max].
void checkParamValue(const std::string& name, const std::string& unit, bool integer, double min, double max,
                     double v);

// A "name=value" assignment split at its first '='.
struct ParamAssignment {
  std::string name;
  std::string text;  // the value as written
};
// Splits "name=value". Throws ParameterError naming the assignment when it has no '=' or no name.
[[nodiscard]] ParamAssignment splitParamAssignment(const std::string& assignment);
// Parses a value: a number (all of `text`); "true"/"false" too for unit "bool"; for a parameter with
// `choices`, one of their names (its index). Throws ParameterError naming the parameter otherwise.
[[nodiscard]] double parseParamValue(const std::string& name, const std::string& unit, const std::string& text,
                                     const std::vector<std::string>& choices = {});
// The value as --list-params and the outputs write it: the choice's name, else formatValue(v).
[[nodiscard]] std::string paramText(double v, const std::vector<std::string>& choices);

// checkParamValue with the name, unit, integer flag and range of `p`.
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
    const double v = parseParamValue(p.name, p.unit, a.text, p.choices);
    checkParam(p, v);
    p.set(params, v);
    return;
  }
  throw ParameterError("unknown parameter '" + a.name + "' (run '" + list_hint + "')");
}

// The parameter that is the number or bool member `member` of Params.
template <class Params, class T>
ParamSpec<Params> memberParam(std::string name, std::string unit, std::string reason, double min, double max,
                              T Params::*member) {
  ParamSpec<Params> p;
  p.name = std::move(name);
  p.unit = std::move(unit);
  p.reason = std::move(reason);
  p.min = min;
  p.max = max;
  p.integer = !std::is_floating_point_v<T>;
  p.get = [member](const Params& q) { return static_cast<double>(q.*member); };
  p.set = [member](Params& q, double v) {
    if constexpr (std::is_same_v<T, bool>) q.*member = v != 0;
    else q.*member = static_cast<T>(v);
  };
  return p;
}

// The parameter that is the enum member `member` of Params, whose values 0, 1, ... are named `choices`.
template <class Params, class E>
ParamSpec<Params> choiceParam(std::string name, std::vector<std::string> choices, std::string reason,
                              E Params::*member) {
  ParamSpec<Params> p;
  p.name = std::move(name);
  p.unit = "choice";
  p.reason = std::move(reason);
  p.min = 0;
  p.max = static_cast<double>(choices.size()) - 1;
  p.integer = true;
  p.choices = std::move(choices);
  p.get = [member](const Params& q) { return static_cast<double>(q.*member); };
  p.set = [member](Params& q, double v) { q.*member = static_cast<E>(static_cast<int>(v)); };
  return p;
}

// A parameter of the part `member` of Outer, seen through Outer (e.g. a planner parameter in a
// mission's parameters); same name, unit, range and reason.
template <class Outer, class Inner>
ParamSpec<Outer> nestedParam(const ParamSpec<Inner>& inner, Inner Outer::*member) {
  ParamSpec<Outer> p;
  p.name = inner.name;
  p.unit = inner.unit;
  p.reason = inner.reason;
  p.min = inner.min;
  p.max = inner.max;
  p.integer = inner.integer;
  p.choices = inner.choices;
  p.get = [get = inner.get, member](const Outer& q) { return get(q.*member); };
  p.set = [set = inner.set, member](Outer& q, double v) { set(q.*member, v); };
  return p;
}

// Checks every parameter of `params` against its range.
template <class Params>
void checkAllParams(const std::vector<ParamSpec<Params>>& table, const Params& params) {
  for (const ParamSpec<Params>& p : table) checkParam(p, p.get(params));
}

}  // namespace surfront
