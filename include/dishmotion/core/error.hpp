#pragma once
/// @file
/// Errors: a broken contract (NaN input, a value outside a limit, a malformed configuration) is thrown as one
/// of these, with a message that names the value and the limit (and, for files, the line). Expected outcomes
/// (a solver that did not converge) are not errors: they are returned, marked [[nodiscard]].

#include <cstddef>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace dishmotion {

/// What went wrong, for callers that map errors to exit codes or Python exception types.
enum class ErrorKind {
  kInput,        ///< a value that is not a finite number, or of the wrong size or kind
  kLimit,        ///< a pose or a stroke outside its limits, or a target that cannot be reached
  kConfig,       ///< a configuration file that cannot be parsed or is incomplete or inconsistent
  kSingularity,  ///< a configuration at which the requested quantity does not exist
  kStore,        ///< a record (the service's SQLite file) that could not be read or written
};

/// Base of every error the library throws; only its typed subclasses are thrown (the constructor is
/// protected), so that a caller can catch exactly the kind it handles.
class Error : public std::runtime_error {
 public:
  ErrorKind kind() const noexcept { return kind_; }

 protected:
  Error(ErrorKind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}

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

/// A configuration at which the requested quantity does not exist (a keyhole of an XY mount).
class SingularityError : public Error {
 public:
  explicit SingularityError(const std::string& message) : Error(ErrorKind::kSingularity, message) {}
};

/// A record that could not be written or read (a full or read-only disk, a damaged file): the operation did
/// not happen. The message names the file and SQLite's reason.
class StoreError : public Error {
 public:
  explicit StoreError(const std::string& message) : Error(ErrorKind::kStore, message) {}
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

/// Where a description came from: its file and the lines of its parts, so that an inconsistency that a model
/// finds after parsing (a leg whose pivot and joint coincide, a park position outside its stroke) is reported
/// at the file and line of the part concerned, as a parse error is. Parts are named "kind:name" ("leg:Z1",
/// "axis:AX", "focus_change"); "" is the file's top. Descriptions built in code have no file.
struct Origin {
  std::string file;                                ///< a path, "preset:<name>", or empty
  std::vector<std::pair<std::string, int>> lines;  ///< part → line (1-based)

  void add(std::string part, int line) { lines.emplace_back(std::move(part), line); }
  /// The part's line, else the top's, else 1 (0 when there is no file).
  int line(std::string_view part) const;
  /// Throws ConfigError "<file>:<line>: <message>" at the part's line ("(built in code): …", line 0, without
  /// a file).
  [[noreturn]] void fail(std::string_view part, const std::string& message) const;
};

/// Throws `e` again, of the same class and with the same fields, with "element <index>: " before its message:
/// calls over arrays name the element that failed.
[[noreturn]] void rethrow_for_element(std::size_t index, const Error& e);

}  // namespace dishmotion
