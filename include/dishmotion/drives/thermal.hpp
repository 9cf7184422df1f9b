#pragma once
/// @file
/// The motor's first-order thermal model (report §2.1 and paragraph 10; spec drives.md §3 check 10): the
/// steady rise at rms torque T is ΔT_nom·(T/T_cont)², reached with time constant τ: from cold,
/// ΔT(t) = ΔT_ss·(1 − e^(−t/τ)).

namespace dishmotion::drives {

/// Steady temperature rise [K] at rms torque `torque` for a motor rated ΔT_nom at T_cont.
double steady_rise(double torque, double continuous_torque, double rated_rise);

/// Rise after running `time` [s] from cold at a steady rise `steady` [K], time constant τ [s].
double rise_after(double steady, double time, double tau);

/// How long [s] a motor can give k times its continuous torque from cold before it reaches its rated rise:
/// τ·ln(k²/(k² − 1)); infinite for k ≤ 1. k = 2 gives τ·ln(4/3) ≈ 0.288·τ (the report's "a tenth of τ"
/// is conservative).
double overload_time(double k, double tau);

}  // namespace dishmotion::drives
