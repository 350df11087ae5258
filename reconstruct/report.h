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

/// The fields of a sequence reconstruction's report that its options decide:
/// command, solver, preset (`preset`, or "default" for irls without one),
/// alpha, weights, temporal, features, layers, configuration, empty windows
/// and outputs, default_configuration where `default_configuration` is not
/// empty, and with temporal terms beta, beta_zero, window and step.
nlohmann::json SequenceReportHeader(const SequenceOptions& options,
                                    const FrameSequence& sequence,
                                    const std::string& preset,
                                    const std::string& default_configuration);

/// The run's memory: limit_bytes (options.solver.memory_limit),
/// window_estimate_bytes, address_space_needed_bytes, resident_at_open_bytes
/// and peak_resident_bytes (so far).
nlohmann::json MemoryJson(const SequenceOptions& options,
                          const SequenceReconstructor& reconstructor);

}  // namespace tgpt
