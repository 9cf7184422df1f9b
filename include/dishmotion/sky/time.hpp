#pragma once
/// @file
/// UTC instants as ERFA's two-part Julian dates, from and to ISO 8601 text ("2026-12-13T20:00:00", with or
/// without a trailing "Z", fractional seconds allowed). Leap seconds are handled by ERFA (eraDtf2d,
/// eraD2dtf).

#include <string>
#include <string_view>

namespace dishmotion::sky {

/// A UTC instant: quasi-Julian date jd1 + jd2 (ERFA's convention for UTC).
struct UtcInstant {
  double jd1 = 0.0;
  double jd2 = 0.0;
};

/// Throws InputError naming the text when it is not an ISO 8601 UTC date and time ERFA accepts.
UtcInstant parse_utc(std::string_view iso);
/// "YYYY-MM-DDTHH:MM:SS.sssZ" (milliseconds).
std::string format_utc(const UtcInstant& t);
/// t plus `seconds` of UTC (not across a leap second: see the caller's check).
UtcInstant add_seconds(const UtcInstant& t, double seconds);
/// Seconds since 1970-01-01 00:00 UTC (POSIX time: days of 86 400 s, leap seconds not counted) and back.
double to_unix_seconds(const UtcInstant& t);
UtcInstant from_unix_seconds(double seconds);
/// A time given as seconds since 1970 ("1765000000.5") or as ISO 8601 UTC → seconds since 1970. Throws
/// InputError "<what> = '<text>': …" for anything else.
double parse_unix_time(std::string_view text, std::string_view what);
/// TAI − UTC [s] at t (ERFA's table; status +1 "dubious year" is not an error).
double tai_minus_utc(const UtcInstant& t);

}  // namespace dishmotion::sky
