// The JSON form of what a reconstruction did: the CLI's --json and the
// Python module's summaries are these objects (docs/reconstruction.md lists
// the fields).
#pragma once

#include <nlohmann/json.hpp>

#include "reconstruct/reconstruct_frame.h"
#include "reconstruct/sequence_reconstructor.h"
#include "reconstruct/solver.h"

namespace tgpt {

/// One channel's solver summary: solver, termination, iterations, residuals,
/// objective, seconds, message, brief_report (and full_report when set).
nlohmann::json SolverSummaryJson(const SolverSummary& summary);

/// A solved window: terms, temporal_rows, motion_compensated_rows, the
/// feature regression's summary ("features") when it ran, and "channels",
/// one SolverSummaryJson per channel with its name (R, G, B).
nlohmann::json ResultJson(const ReconstructResult& result);

/// One window of `reconstructor`'s plan: window, first_frame, last_frame,
/// and, when it was solved here (not read from --parts), ResultJson and
/// what --sanitize set to 0.
nlohmann::json WindowJson(const SequenceReconstructor& reconstructor, const WindowSolution& window);

}  // namespace tgpt
