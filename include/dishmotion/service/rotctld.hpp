#pragma once
/// @file
/// Hamlib's rotctld protocol (spec service.md §6), the front that gpredict, `rotctl -m 2` and other Hamlib
/// clients drive an az/el mount through, for an XY mount served by the Service. Without sockets: the daemon
/// reads lines and writes each reply in one write (gpredict reads a reply with one recv() of 128 bytes).
///
/// The protocol as Hamlib 4.5.4's rotctld speaks it (tests/rotctl_parse.c, and the replies of `rotctld -m 1`
/// compared line by line in tests/protocols): one command a line, a letter or `\long_name`; an optional
/// first character `+` (extended replies, one item a line) or `;` `|` `,` (extended, on one line with that
/// separator); `RPRT 0` after a command that sets, the values alone after one that gets, `RPRT -N` on an
/// error. Commands: `P`/`\set_pos AZ EL`, `p`/`\get_pos`, `S`/`\stop`, `K`/`\park`, `M`/`\move DIR SPEED`,
/// `_`/`\get_info`, `s`/`\get_status`, `\dump_state`, `q`/`Q` (closes). Degrees, azimuth from North through
/// East (Hamlib's convention and the service's `point`).
///
/// Where it differs from rotctld, on purpose: a line is a command (rotctld reads words across lines, so that
/// `P 10` waits for the elevation on the next line; here it is answered `RPRT -1` at once); an unknown
/// command is answered `RPRT -4` (rotctld writes only to its own stderr, and the client waits for its
/// timeout); NaN and infinities are refused (`RPRT -1`); `s` names each flag once (4.5.4 repeats the list).
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "dishmotion/service/commands.hpp"

namespace dishmotion::service {

class Service;

/// Hamlib's error codes, as `RPRT -N` (Hamlib's rig.h: RIG_EINVAL 1, RIG_ENIMPL 4, RIG_ERJCTED 9,
/// RIG_ENAVAIL 11).
namespace hamlib {
inline constexpr int kInvalid = 1;         ///< a value out of range or malformed; a target refused
inline constexpr int kNotImplemented = 4;  ///< no such command
inline constexpr int kRejected = 9;        ///< refused by the state (not enabled, a fault, busy)
inline constexpr int kNotAvailable = 11;   ///< a command of Hamlib's table that this mount lacks
}  // namespace hamlib

/// One client's session. Holds nothing of the mount: every command goes through Service::submit, every
/// reading comes from Service::status.
class RotctldSession {
 public:
  /// `who`: the client's address (recorded with its commands). Throws InputError when the service's
  /// positioner is not an XY mount (rotctld speaks az/el).
  RotctldSession(Service& service, std::string who);

  /// Longest line accepted [bytes]; a longer one is answered RPRT -1 and dropped (the daemon reads at most
  /// this much before a newline).
  static constexpr std::size_t kMaxLine = 256;

  /// One line, without its '\n' (a trailing '\r' is ignored). Returns the whole reply (empty for a blank
  /// line or a comment, which rotctld does not answer); `close` is set by q and Q.
  std::string handle(std::string_view line, bool& close);

 private:
  std::string command(std::string_view line, bool& close);
  int execute(int letter, const std::vector<std::string>& args, bool ext, char sep, std::string& out,
              bool& values);
  int request(const nlohmann::json& request);  // through the API's request (parse_command)
  int send(CommandKind kind);                   // typed
  Service& s_;
  std::string who_;
  double min_el_deg_ = 0.0;
};

}  // namespace dishmotion::service
