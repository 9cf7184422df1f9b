// The command × state table (service/commands.hpp) against the rules of spec service.md §2-§3, stated here
// on their own terms (not read from the table), and against its copy in docs/service.md.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

#include "dishmotion/service/commands.hpp"

using namespace dishmotion::service;

namespace {

bool any_of(MotionState m, std::initializer_list<MotionState> l) {
  for (MotionState x : l)
    if (x == m) return true;
  return false;
}

// Spec service.md §2-§3 and DISCOS's minor-servo rules, each command on its own.
bool expected(CommandKind k, SummaryState s, MotionState m) {
  const bool enabled = s == SummaryState::kEnabled;
  switch (k) {
    case CommandKind::kEnable:  // FAULT is left only by reset or standby
      return s != SummaryState::kFault;
    case CommandKind::kDisable:  // from a connected state
      return s == SummaryState::kDisabled || s == SummaryState::kEnabled;
    case CommandKind::kStandby:  // always (and it leaves FAULT)
      return true;
    case CommandKind::kReset:
      return s == SummaryState::kFault;
    case CommandKind::kSetup:
    case CommandKind::kPark:  // refused while starting, parking, scanning or changing focus
      return enabled && !any_of(m, {MotionState::kStarting, MotionState::kParking, MotionState::kScanning,
                                    MotionState::kTransferToPrimary, MotionState::kTransferToSecondary});
    case CommandKind::kStop:
    case CommandKind::kMove:
    case CommandKind::kFocusChange:
    case CommandKind::kProgramTrack:
    case CommandKind::kPoint:
    case CommandKind::kTrack:  // motions: ENABLED, superseding whatever runs
      return enabled;
    case CommandKind::kElevationTracking:  // the polynomials of the receiver set up
      return enabled && m != MotionState::kUnconfigured;
    case CommandKind::kBeamSwitch:
    case CommandKind::kScan:  // about the focus of a receiver set up
      return enabled && !any_of(m, {MotionState::kUnconfigured, MotionState::kParking, MotionState::kParked});
    case CommandKind::kConfigure:  // only when stationary (the controller also checks the speeds)
      return m != MotionState::kTracking;
    case CommandKind::kSetOffset:
    case CommandKind::kClearOffset:
    case CommandKind::kSetElevation:
    case CommandKind::kSimulateFault:  // taken in any state (the values are checked on their own)
      return true;
  }
  return false;
}

}  // namespace

TEST(CommandStates, EveryCommandInEveryStateAsTheSpecSays) {
  int refused = 0;
  for (int k = 0; k < kCommandKinds; ++k)
    for (int s = 1; s < kSummaryStates; ++s)  // OFFLINE: no service to answer
      for (int m = 0; m < kMotionStates; ++m) {
        const auto kind = static_cast<CommandKind>(k);
        const auto summary = static_cast<SummaryState>(s);
        const auto motion = static_cast<MotionState>(m);
        const Answer a = check_state(kind, summary, motion);
        EXPECT_EQ(a.accepted, expected(kind, summary, motion))
            << to_string(kind) << " in " << to_string(summary) << "/" << to_string(motion) << ": " << a.reason;
        if (!a.accepted) {
          ++refused;
          EXPECT_EQ(a.code, Refusal::kState) << to_string(kind);
          EXPECT_TRUE(a.by_state());
          // The reason names the state that refuses it.
          const bool names = a.reason.find(to_string(summary)) != std::string::npos ||
                             a.reason.find(to_string(motion)) != std::string::npos;
          EXPECT_TRUE(names) << a.reason;
        }
      }
  EXPECT_GT(refused, 300);
}

TEST(CommandStates, TheDocumentedTableIsTheOneTheServiceApplies) {
  const std::string path = std::string(DISHMOTION_SOURCE_DIR) + "/docs/service.md";
  std::ifstream in(path);
  ASSERT_TRUE(in) << path;
  std::stringstream doc;
  doc << in.rdbuf();
  EXPECT_NE(doc.str().find(state_table_markdown()), std::string::npos)
      << "docs/service.md must hold the command x state table as the service applies it:\n"
      << state_table_markdown();
}

TEST(CommandStates, RefusalCodesHaveDistinctDocumentedNames) {
  const std::string path = std::string(DISHMOTION_SOURCE_DIR) + "/docs/service.md";
  std::ifstream in(path);
  std::stringstream doc;
  doc << in.rdbuf();
  for (int r = 1; r < kRefusals; ++r) {
    const std::string name(to_string(static_cast<Refusal>(r)));
    ASSERT_FALSE(name.empty());
    for (int q = 1; q < r; ++q) EXPECT_NE(name, to_string(static_cast<Refusal>(q)));
    EXPECT_NE(doc.str().find("| `" + name + "` |"), std::string::npos) << name << " is not in docs/service.md";
  }
  EXPECT_TRUE(refused_by_state(Refusal::kQueueFull));
  EXPECT_FALSE(refused_by_state(Refusal::kStroke));
}
