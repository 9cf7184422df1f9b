#include "dishmotion/service/commands.hpp"

#include <fmt/format.h>

namespace dishmotion::service {

// ---- names -----------------------------------------------------------------------------------------------

std::string_view to_string(SummaryState s) {
  constexpr std::string_view n[] = {"OFFLINE", "STANDBY", "DISABLED", "ENABLED", "FAULT"};
  return n[static_cast<int>(s)];
}
std::string_view to_string(MotionState s) {
  constexpr std::string_view n[] = {"UNCONFIGURED",
                                    "STARTING",
                                    "READY",
                                    "TRACKING",
                                    "SCANNING",
                                    "BEAM_SWITCHING",
                                    "TRANSFER_TO_PRIMARY",
                                    "TRANSFER_TO_SECONDARY",
                                    "PARKING",
                                    "PARKED",
                                    "STOPPING"};
  return n[static_cast<int>(s)];
}
std::string_view to_string(CommandKind k) {
  constexpr std::string_view n[] = {"enable",
                                    "disable",
                                    "standby",
                                    "reset",
                                    "setup",
                                    "park",
                                    "stop",
                                    "move",
                                    "set_offset",
                                    "clear_offset",
                                    "elevation_tracking",
                                    "set_elevation",
                                    "beam_switch",
                                    "focus_change",
                                    "scan",
                                    "configure",
                                    "simulate_fault",
                                    "program_track",
                                    "point",
                                    "track"};
  return n[static_cast<int>(k)];
}
std::string_view to_string(Refusal r) {
  constexpr std::string_view n[] = {"",      "state", "queue_full", "elevation", "stroke",
                                    "interlock", "speed", "reach",      "argument",  "store"};
  return n[static_cast<int>(r)];
}

bool subreflector_only(CommandKind k) {
  switch (k) {
    case CommandKind::kSetup:
    case CommandKind::kElevationTracking:
    case CommandKind::kSetElevation:
    case CommandKind::kBeamSwitch:
    case CommandKind::kFocusChange:
      return true;
    default:
      return false;
  }
}
bool xy_only(CommandKind k) { return k == CommandKind::kPoint || k == CommandKind::kTrack; }

// ---- the commands ----------------------------------------------------------------------------------------

namespace {

// Command's variant holds the structs in CommandKind's order: kind() is the index.
template <std::size_t... I>
constexpr bool in_kind_order(std::index_sequence<I...>) {
  return ((static_cast<std::size_t>(std::variant_alternative_t<I, Command::Args>::kind) == I) && ...);
}
static_assert(std::variant_size_v<Command::Args> == kCommandKinds);
static_assert(in_kind_order(std::make_index_sequence<kCommandKinds>{}));

template <std::size_t... I>
Command defaults(std::size_t k, std::index_sequence<I...>) {
  Command::Args a;
  ((k == I ? void(a.emplace<I>()) : void()), ...);
  return std::visit([](auto& x) { return Command(std::move(x)); }, a);
}

}  // namespace

Command Command::of(CommandKind k) {
  return defaults(static_cast<std::size_t>(k), std::make_index_sequence<kCommandKinds>{});
}

// ---- the command × state table ---------------------------------------------------------------------------

namespace {

constexpr std::uint8_t bit(SummaryState s) { return static_cast<std::uint8_t>(1U << static_cast<int>(s)); }
constexpr std::uint16_t bit(MotionState s) { return static_cast<std::uint16_t>(1U << static_cast<int>(s)); }

constexpr std::uint8_t kAnySummary = 0xFF;
constexpr std::uint8_t kEnabledOnly = bit(SummaryState::kEnabled);
constexpr std::uint8_t kNotFault = static_cast<std::uint8_t>(kAnySummary & ~bit(SummaryState::kFault));
constexpr std::uint8_t kConnected = bit(SummaryState::kDisabled) | bit(SummaryState::kEnabled);
// DISCOS's rule: setup and park wait for a setup, a park, a scan or a focus change to end (or a stop).
constexpr std::uint16_t kBusy = bit(MotionState::kStarting) | bit(MotionState::kParking) |
                                bit(MotionState::kScanning) | bit(MotionState::kTransferToPrimary) |
                                bit(MotionState::kTransferToSecondary);
constexpr std::uint16_t kUnset = bit(MotionState::kUnconfigured);
constexpr std::uint16_t kNoReceiver = kUnset | bit(MotionState::kParking) | bit(MotionState::kParked);

constexpr std::array<StateRule, kCommandKinds> kTable = {{
    /* enable             */ {kNotFault, 0, ""},
    /* disable            */ {kConnected, 0, ""},
    /* standby            */ {kAnySummary, 0, ""},
    /* reset              */ {bit(SummaryState::kFault), 0, ""},
    /* setup              */ {kEnabledOnly, kBusy, "DISCOS's rule: wait for it to end, or stop it"},
    /* park               */ {kEnabledOnly, kBusy, "DISCOS's rule: wait for it to end, or stop it"},
    /* stop               */ {kEnabledOnly, 0, ""},
    /* move               */ {kEnabledOnly, 0, ""},
    /* set_offset         */ {kAnySummary, 0, ""},
    /* clear_offset       */ {kAnySummary, 0, ""},
    /* elevation_tracking */ {kEnabledOnly, kUnset, "it needs a setup first"},
    /* set_elevation      */ {kAnySummary, 0, ""},
    /* beam_switch        */ {kEnabledOnly, kNoReceiver, "it needs a receiver set up"},
    /* focus_change       */ {kEnabledOnly, 0, ""},
    /* scan               */ {kEnabledOnly, kNoReceiver, "it needs a receiver set up"},
    /* configure          */ {kAnySummary, bit(MotionState::kTracking), "configure only when stationary"},
    /* simulate_fault     */ {kAnySummary, 0, ""},
    /* program_track      */ {kEnabledOnly, 0, ""},
    /* point              */ {kEnabledOnly, 0, ""},
    /* track              */ {kEnabledOnly, 0, ""},
}};

std::string summaries_needed(std::uint8_t m) {
  std::string out;
  for (int s = 1; s < kSummaryStates; ++s)  // OFFLINE is the fronts' (no service), never the loop's
    if ((m >> s) & 1U) out += fmt::format("{}{}", out.empty() ? "" : ", ", to_string(static_cast<SummaryState>(s)));
  return out;
}

}  // namespace

const StateRule& state_rule(CommandKind k) { return kTable[static_cast<std::size_t>(k)]; }

Answer check_state(CommandKind k, SummaryState summary, MotionState motion) {
  const StateRule& r = state_rule(k);
  const std::string_view name = to_string(k);
  if (!((r.summaries >> static_cast<int>(summary)) & 1U)) {
    if (k == CommandKind::kReset)
      return Answer::refuse(Refusal::kState, fmt::format("nothing to reset: the service is {}", to_string(summary)));
    if (summary == SummaryState::kFault)
      return Answer::refuse(Refusal::kState,
                            fmt::format("{} is refused in FAULT: reset first, once the cause is gone (or standby)", name));
    return Answer::refuse(Refusal::kState, fmt::format("{} needs the {} state; the service is {}", name,
                                                       summaries_needed(r.summaries), to_string(summary)));
  }
  if ((r.refused >> static_cast<int>(motion)) & 1U)
    return Answer::refuse(Refusal::kState,
                          fmt::format("{} is refused while {} ({})", name, to_string(motion), r.why));
  return Answer::accept();
}

std::string state_table_markdown() {
  std::string out = "| command | taken in | refused while |\n|---|---|---|\n";
  for (int k = 0; k < kCommandKinds; ++k) {
    const StateRule& r = kTable[static_cast<std::size_t>(k)];
    std::string refused;
    for (int m = 0; m < kMotionStates; ++m)
      if ((r.refused >> m) & 1U)
        refused += fmt::format("{}`{}`", refused.empty() ? "" : ", ", to_string(static_cast<MotionState>(m)));
    if (!refused.empty()) refused += fmt::format(" ({})", r.why);
    out += fmt::format("| `{}` | {} | {} |\n", to_string(static_cast<CommandKind>(k)),
                       r.summaries == kAnySummary ? std::string("any") : summaries_needed(r.summaries),
                       refused.empty() ? "—" : refused);
  }
  return out;
}

}  // namespace dishmotion::service
