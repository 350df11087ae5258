#include "reconstruct/report.h"

#include "io/memory.h"

namespace tgpt {

nlohmann::json SolverSummaryJson(const SolverSummary& s) {
  nlohmann::json j = {{"solver", s.solver},
                      {"termination", TerminationName(s.termination)},
                      {"iterations", s.iterations},
                      {"inner_iterations", s.inner_iterations},
                      {"initial_residual", s.initial_residual},
                      {"final_residual", s.final_residual},
                      {"initial_objective", s.initial_objective},
                      {"objective", s.objective},
                      {"primal_residual", s.primal_residual},
                      {"dual_residual", s.dual_residual},
                      {"seconds", s.seconds},
                      {"message", s.message},
                      {"brief_report", s.BriefReport()}};
  if (!s.full_report.empty()) j["full_report"] = s.full_report;
  return j;
}

nlohmann::json ResultJson(const ReconstructResult& result) {
  nlohmann::json j;
  j["terms"] = result.terms;
  j["temporal_rows"] = result.temporal_rows;
  j["motion_compensated_rows"] = result.moving_temporal_rows;
  j["channels_in_sequence"] = result.channels_in_sequence;
  if (result.tiles > 0) j["tiles"] = {{"count", result.tiles}, {"size", result.tile_size}};
  if (const auto& g = result.regression) {
    j["features"] = {{"pixels", g->pixels},
                     {"fallbacks", g->fallbacks},
                     {"clamped", g->clamped},
                     {"moved_energy", g->moved_energy},
                     {"max_gain_change", g->max_gain_change},
                     {"effective_neighbours", g->effective_neighbours},
                     {"albedo_regressors", g->albedo_regressors},
                     {"seconds", g->seconds}};
  }
  j["channels"] = nlohmann::json::array();
  const char* names[3] = {"R", "G", "B"};
  for (size_t c = 0; c < result.summaries.size(); ++c) {
    nlohmann::json cj = SolverSummaryJson(result.summaries[c]);
    cj["channel"] = c < 3 ? names[c] : "";
    j["channels"].push_back(cj);
  }
  return j;
}

nlohmann::json WindowJson(const SequenceReconstructor& r, const WindowSolution& w) {
  nlohmann::json j = {{"window", w.index},
                      {"first_frame", r.frame_number(w.frames.begin)},
                      {"last_frame", r.frame_number(w.frames.end - 1)}};
  if (w.result.summaries.empty()) return j;  // read from --parts: no report
  j.update(ResultJson(w.result));
  if (!w.sanitized.empty()) j["sanitized"] = w.sanitized;
  return j;
}

nlohmann::json SequenceReportHeader(const SequenceOptions& options,
                                    const FrameSequence& sequence,
                                    const std::string& preset,
                                    const std::string& default_configuration) {
  nlohmann::json report = {
      {"command", "reconstruct"},
      {"solver", options.solver.solver},
      {"preset", options.solver.solver == "irls" && preset.empty() ? "default" : preset},
      {"alpha", options.problem.alpha},
      {"weights", WeightModeName(options.problem.weights)},
      {"temporal", options.problem.temporal},
      {"features", options.features.has_value()},
      {"layers", sequence.layer_map().description()},
      {"configuration", options.Fingerprint()},
      {"windows", nlohmann::json::array()},
      {"outputs", nlohmann::json::array()}};
  if (!default_configuration.empty()) report["default_configuration"] = default_configuration;
  if (options.problem.temporal) {
    report["beta"] = options.problem.beta;
    report["beta_zero"] = options.problem.beta_zero;
    report["window"] = options.window;
    report["step"] = options.step;
  }
  return report;
}

nlohmann::json MemoryJson(const SequenceOptions& options,
                          const SequenceReconstructor& reconstructor) {
  return {{"limit_bytes", options.solver.memory_limit},
          {"window_estimate_bytes", reconstructor.window_memory_estimate()},
          {"address_space_needed_bytes", reconstructor.address_space_needed()},
          {"resident_at_open_bytes", reconstructor.resident_at_open()},
          {"peak_resident_bytes", PeakResidentBytes()}};
}

}  // namespace tgpt
