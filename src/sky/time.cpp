#include "dishmotion/sky/time.hpp"

#include <erfa.h>
#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "dishmotion/core/error.hpp"
#include "dishmotion/core/units.hpp"

namespace dishmotion::sky {

UtcInstant parse_utc(std::string_view iso) {
  std::string s(iso);
  if (!s.empty() && (s.back() == 'Z' || s.back() == 'z')) s.pop_back();
  int y, mo, d, h, mi, consumed = 0;
  double sec;
  const bool ok =
      std::sscanf(s.c_str(), "%4d-%2d-%2dT%2d:%2d:%lf%n", &y, &mo, &d, &h, &mi, &sec, &consumed) == 6 &&
      consumed == static_cast<int>(s.size());
  if (!ok)
    throw InputError(
        fmt::format("'{}': not an ISO 8601 UTC time (expected YYYY-MM-DDTHH:MM:SS[.sss][Z])", iso));
  UtcInstant t;
  const int st = eraDtf2d("UTC", y, mo, d, h, mi, sec, &t.jd1, &t.jd2);
  // eraDtf2d: < 0 a field out of range; 2 or 3 a time after the end of its day (a second 60 or more that is
  // not a leap second: "05:00:61" must not become 05:01:01); 1 only a dubious year (before UTC or far ahead).
  if (st < 0 || st >= 2)
    throw InputError(fmt::format("'{}': not a valid UTC date and time ({})", iso,
                                 st == -1   ? "year before -4799"
                                 : st == -2 ? "month outside 1-12"
                                 : st == -3 ? "day outside its month"
                                 : st == -4 ? "hour outside 0-23"
                                 : st == -5 ? "minute outside 0-59"
                                 : st == -6 ? "negative second"
                                            : "second 60 or more on a day without a leap second"));
  return t;
}

std::string format_utc(const UtcInstant& t) {
  int y, mo, d, hmsf[4];
  if (eraD2dtf("UTC", 3, t.jd1, t.jd2, &y, &mo, &d, hmsf) < 0) return "invalid";
  return fmt::format("{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:02d}.{:03d}Z", y, mo, d, hmsf[0], hmsf[1], hmsf[2],
                     hmsf[3]);
}

UtcInstant add_seconds(const UtcInstant& t, double seconds) {
  return UtcInstant{t.jd1, t.jd2 + seconds / units::kSecondsPerDay};
}

namespace {
constexpr double kUnixEpochJd = 2440587.5;  // 1970-01-01 00:00 UTC
}

double to_unix_seconds(const UtcInstant& t) {
  // Through the calendar date and the time of day (eraD2dtf): a quasi-JD's fraction of a leap-second day is of
  // 86 401 s, which POSIX time does not count.
  int y, mo, d, hmsf[4];
  if (eraD2dtf("UTC", 9, t.jd1, t.jd2, &y, &mo, &d, hmsf) < 0)
    throw InputError("date outside ERFA's calendar range");
  double djm0 = 0, djm = 0;
  if (eraCal2jd(y, mo, d, &djm0, &djm) != 0) throw InputError("date outside ERFA's calendar range");
  const double days = (djm0 - kUnixEpochJd) + djm;
  return days * units::kSecondsPerDay + hmsf[0] * 3600.0 + hmsf[1] * 60.0 + hmsf[2] + hmsf[3] * 1e-9;
}

UtcInstant from_unix_seconds(double seconds) {
  // The calendar date and the time of day, then ERFA's quasi-JD of them (as parse_utc), so that a leap-second
  // day's fraction is ERFA's.
  const double days = std::floor(seconds / units::kSecondsPerDay);
  const double sod = seconds - days * units::kSecondsPerDay;
  int y, mo, d;
  double fd;
  if (eraJd2cal(kUnixEpochJd + days, 0.0, &y, &mo, &d, &fd) != 0)
    throw InputError(fmt::format("{} s since 1970 is outside ERFA's calendar range", seconds));
  const int h = static_cast<int>(sod / 3600), mi = static_cast<int>((sod - h * 3600.0) / 60);
  UtcInstant t;
  if (eraDtf2d("UTC", y, mo, d, h, mi, sod - h * 3600.0 - mi * 60.0, &t.jd1, &t.jd2) < 0)
    throw InputError(fmt::format("{} s since 1970 is outside ERFA's calendar range", seconds));
  return t;
}

double parse_unix_time(std::string_view text, std::string_view what) {
  const std::string s(text);
  char* end = nullptr;
  const double x = std::strtod(s.c_str(), &end);
  if (!s.empty() && end && *end == '\0' && std::isfinite(x)) return x;
  try {
    return to_unix_seconds(parse_utc(s));
  } catch (const InputError&) {
    throw InputError(fmt::format(
        "{} = '{}': a time in seconds since 1970 or ISO 8601 UTC (2026-12-16T10:00:00)", what, s));
  }
}

double tai_minus_utc(const UtcInstant& t) {
  int y, mo, d;
  double fd, dat = 0.0;
  if (eraJd2cal(t.jd1, t.jd2, &y, &mo, &d, &fd) != 0) throw InputError("date outside ERFA's calendar range");
  if (eraDat(y, mo, d, fd, &dat) < 0) throw InputError("date outside ERFA's leap-second table");
  return dat;
}

}  // namespace dishmotion::sky
