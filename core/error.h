// Exceptions thrown at API and io boundaries. Messages name the file or parameter and what is wrong.
#pragma once

#include <stdexcept>
#include <string>

namespace surfront {

// Base of every surfront exception.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A file could not be read or written, or its content is not what it claims.
class IoError : public Error {
 public:
  // The message is "<path>: <what>".
  IoError(const std::string& path, const std::string& what) : Error(path + ": " + what), path_(path) {}
  // The file (or stand-in name, such as "<png>") the error is about.
  [[nodiscard]] const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// A parameter or argument is out of range or malformed.
class ParameterError : public Error {
 public:
  using Error::Error;
};

// A request would exceed a resource limit (memory budget).
class LimitError : public Error {
 public:
  using Error::Error;
};

}  // namespace surfront
