// libFuzzer target for one of the library's parsers, chosen at compile time by DISHMOTION_FUZZ_PARSER (see
// fuzz/CMakeLists.txt): every input must either parse, or be refused with one of the library's errors
// (dishmotion::Error). Anything else — another exception, a crash, a leak, undefined behaviour (ASan/UBSan),
// a hang (libFuzzer's -timeout) — is a finding. What parses is also built into its model, since the models
// validate what the readers pass on.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include "dishmotion/config/drives_config.hpp"
#include "dishmotion/config/positioner_config.hpp"
#include "dishmotion/config/receivers_config.hpp"
#include "dishmotion/config/service_config.hpp"
#include "dishmotion/config/subreflector_config.hpp"
#include "dishmotion/config/xy_config.hpp"
#include "dishmotion/core/error.hpp"
#include "dishmotion/drives/friction.hpp"
#include "dishmotion/subreflector/elevation_tracking.hpp"
#include "dishmotion/xy/track.hpp"

namespace dm = dishmotion;

namespace {

void parse(std::string_view text) {
  const std::string source = "fuzz";
#if DISHMOTION_FUZZ_PARSER == 1
  (void)dm::subreflector::Subreflector(dm::config::parse_subreflector(text, source));
#elif DISHMOTION_FUZZ_PARSER == 2
  (void)dm::xy::XyMount(dm::config::parse_xy_mount(text, source));
#elif DISHMOTION_FUZZ_PARSER == 3
  (void)dm::config::parse_sites(text, source);
#elif DISHMOTION_FUZZ_PARSER == 4
  (void)dm::config::parse_drives(text, source);
#elif DISHMOTION_FUZZ_PARSER == 5
  (void)dm::config::parse_motor_catalog(text, source);
#elif DISHMOTION_FUZZ_PARSER == 6
  (void)dm::config::parse_positioner(text, source);
#elif DISHMOTION_FUZZ_PARSER == 7
  (void)dm::config::parse_receivers(text, source);
#elif DISHMOTION_FUZZ_PARSER == 8
  (void)dm::subreflector::parse_laser_tracker(text, source);
#elif DISHMOTION_FUZZ_PARSER == 9
  (void)dm::xy::parse_azel_track(text, source);
#elif DISHMOTION_FUZZ_PARSER == 10
  (void)dm::drives::parse_friction_csv(std::string(text), source);
#elif DISHMOTION_FUZZ_PARSER == 11
  (void)dm::config::parse_service_config(text, source);
#else
#error "DISHMOTION_FUZZ_PARSER must name a parser (fuzz/CMakeLists.txt)"
#endif
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    parse(text);
  } catch (const dm::ConfigError& e) {
    // A refusal must say where: the source and a line of the input (1-based; an empty input has line 1, and
    // the last line is one past the last newline).
    const long lines = static_cast<long>(std::count(text.begin(), text.end(), '\n')) + 1;
    if (e.source() != "fuzz" || e.line() < 1 || e.line() > lines) {
      std::fprintf(stderr, "ConfigError without its place: %s\n", e.what());
      std::abort();
    }
  } catch (const dm::Error&) {
    // A refusal of another kind (a model that cannot exist): expected.
  }
  return 0;  // any other exception escapes and libFuzzer reports it
}
