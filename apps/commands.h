// The tgpt subcommands. Each Add*Command registers its options on `app` and
// sets `*run` to the function main() calls when that subcommand was chosen.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>

namespace tgpt {

using CommandRunner = std::function<int()>;

/// tgpt info FILE...: size, layers, attributes, value ranges, non-finite counts.
void AddInfoCommand(CLI::App& app, CommandRunner* run);

/// tgpt reconstruct: screened Poisson reconstruction of a frame sequence.
void AddReconstructCommand(CLI::App& app, CommandRunner* run);

/// tgpt metrics: relMSE, MSE, SSIM, temporal error and tOF against a reference.
void AddMetricsCommand(CLI::App& app, CommandRunner* run);

/// tgpt video: tonemapped H.264 video, optionally side by side with labels.
void AddVideoCommand(CLI::App& app, CommandRunner* run);

/// tgpt render: path-trace frames of an animated scene.
void AddRenderCommand(CLI::App& app, CommandRunner* run);

/// tgpt farm: Slurm job scripts that render and reconstruct a sequence.
void AddFarmCommand(CLI::App& app, CommandRunner* run);

}  // namespace tgpt
