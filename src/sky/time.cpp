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

double tai_minus_utc(const UtcInstant& t) {
  int y, mo, d;
  double fd, dat = 0.0;
  if (eraJd2cal(t.jd1, t.jd2, &y, &mo, &d, &fd) != 0) throw InputError("date outside ERFA's calendar range");
  if (eraDat(y, mo, d, fd, &dat) < 0) throw InputError("date outside ERFA's leap-second table");
  return dat;
}

}  // namespace dishmotion::sky
