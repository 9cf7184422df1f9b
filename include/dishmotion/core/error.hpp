#pragma once
/// @file
/// Errors: a broken contract (NaN input, a value outside a limit, a malformed configuration) is thrown as one
/// of these, with a message that names the value and the limit (and, for files, the line). Expected outcomes
/// (a solver that did not converge) are not errors: they are returned, marked [[nodiscard]].

#include <cstddef>
#include <stdexcept>
#include <string>

namespace dishmotion {

/// What went wrong, for callers that map errors to exit codes or Python exception types.
enum class ErrorKind {
  kInput,        ///< a value that is not a finite number, or of the wrong size or kind
  kLimit,        ///< a pose or a stroke outside its limits, or a target that cannot be reached
  kConfig,       ///< a configuration file that cannot be parsed or is incomplete or inconsistent
  kSingularity,  ///< a configuration at which the requested quantity does not exist
};

/// Base of every error the library throws.
class Error : public std::runtime_error {
 public:
  Error(ErrorKind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  ErrorKind kind() const noexcept { return kind_; }

 private:
  ErrorKind kind_;
};

/// A value that is NaN, infinite, or otherwise not an admissible input.
class InputError : public Error {
 public:
  explicit InputError(const std::string& message) : Error(ErrorKind::kInput, message) {}
};

/// A value outside its limit. Carries the quantity's name and, in SI units, the value and the limit.
class LimitError : public Error {
 public:
  LimitError(const std::string& message, std::string quantity, double value, double lower, double upper)
      : Error(ErrorKind::kLimit, message),
        quantity_(std::move(quantity)),
        value_(value),
        lower_(lower),
        upper_(upper) {}
  const std::string& quantity() const noexcept { return quantity_; }
  double value() const noexcept { return value_; }  ///< SI
  double lower() const noexcept { return lower_; }  ///< SI
  double upper() const noexcept { return upper_; }  ///< SI

 private:
  std::string quantity_;
  double value_, lower_, upper_;
};

/// A configuration that is malformed, incomplete or inconsistent; `line()` is 0 when no line applies.
class ConfigError : public Error {
 public:
  ConfigError(const std::string& message, std::string source, int line)
      : Error(ErrorKind::kConfig, message), source_(std::move(source)), line_(line) {}
  const std::string& source() const noexcept { return source_; }
  int line() const noexcept { return line_; }

 private:
  std::string source_;
  int line_;
};

/// Throws `e` again, of the same class and with the same fields, with "element <index>: " before its message:
/// calls over arrays name the element that failed.
[[noreturn]] void rethrow_for_element(std::size_t index, const Error& e);

}  // namespace dishmotion
