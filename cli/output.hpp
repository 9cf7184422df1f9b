#pragma once
// Output helpers of the command-line tool: exit codes, and the error message a user sees.

#include <exception>
#include <string>

#include "dishmotion/core/error.hpp"

namespace dishmotion::cli {

/// Exit codes (scripts rely on them).
enum Exit : int {
  kOk = 0,
  kInternal = 1,      ///< a bug or an unexpected failure
  kUsage = 2,         ///< bad flags, bad input values, bad configuration
  kLimit = 3,         ///< outside the limits, or unreachable
  kNotConverged = 4,  ///< the forward solver did not converge
};

/// Writes `script` to DIR/NAME and runs gnuplot on it in DIR; throws InputError naming the script if gnuplot
/// fails (scripts/setup.sh installs gnuplot-nox).
void run_gnuplot(const std::string& dir, const std::string& name, const std::string& script);

/// Prints "dishmotion: error: <message>" to stderr.
void print_error(const std::string& message);

/// Runs `body`, mapping the library's exceptions to exit codes and messages.

template <class F>
int guarded(F&& body) {
  try {
    return body();
  } catch (const Error& e) {
    print_error(e.what());
    switch (e.kind()) {
      case ErrorKind::kLimit:
      case ErrorKind::kSingularity:
        return kLimit;
      case ErrorKind::kInput:
      case ErrorKind::kConfig:
        return kUsage;
      case ErrorKind::kStore:
        return kInternal;
    }
    return kInternal;
  } catch (const std::exception& e) {
    print_error(e.what());
    return kInternal;
  }
}

}  // namespace dishmotion::cli
