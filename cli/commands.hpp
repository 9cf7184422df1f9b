#pragma once
// The command-line tool's commands. Each add_* registers subcommands on `app`; a parsed leaf stores what it
// will do in `action`, which main() runs after parsing and whose return value is the exit code.

#include <CLI/CLI.hpp>
#include <functional>

namespace dishmotion::cli {

using Action = std::function<int()>;

/// `dishmotion subreflector inverse|forward|feed-table|errors`.
void add_subreflector_commands(CLI::App& app, Action& action);
/// `dishmotion xy inverse|forward|map|figures|track`.
void add_xy_commands(CLI::App& app, Action& action);
/// `dishmotion drives report|fit-friction|select|plot`.
void add_drives_commands(CLI::App& app, Action& action);
/// `dishmotion plan setup|focus-change|beam-switch|track` and `dishmotion simulate`.
void add_operations_commands(CLI::App& app, Action& action);
/// `dishmotion receivers list|import`.
void add_receivers_commands(CLI::App& app, Action& action);
/// `dishmotion ctl …` (the service's client) and `dishmotion telemetry export`.
void add_service_commands(CLI::App& app, Action& action);
/// The operations part of `summary`.
int operations_summary();
/// The drives part of `summary`.
int drives_summary();
/// The RPA part of `summary`.
int xy_summary();
/// `dishmotion summary`: the main job on the built-in presets.
void add_summary_command(CLI::App& app, Action& action);

}  // namespace dishmotion::cli
