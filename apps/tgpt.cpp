// tgpt: temporal gradient-domain rendering toolkit, command-line entry point.
//
// Exit codes: 0 on success, 1 on bad input or any failure, with a single line
// "tgpt: error: ..." on stderr. No exception escapes main().
#include <cstdio>
#include <exception>

#include "apps/cli_util.h"
#include "apps/commands.h"
#include "io/exr_io.h"

int main(int argc, char** argv) {
  try {
    tgpt::SetExrThreads(0);  // every command reads or writes EXRs; --threads lowers it
    CLI::App app{"tgpt: temporal gradient-domain rendering and reconstruction"};
    app.require_subcommand(1);
    tgpt::CommandRunner run;
    tgpt::AddInfoCommand(app, &run);
    tgpt::AddRenderCommand(app, &run);
    tgpt::AddReconstructCommand(app, &run);
    tgpt::AddMetricsCommand(app, &run);
    tgpt::AddVideoCommand(app, &run);
    tgpt::AddFarmCommand(app, &run);
    try {
      app.parse(argc, argv);
    } catch (const CLI::CallForHelp&) {
      std::printf("%s", app.help().c_str());
      return 0;
    } catch (const CLI::CallForAllHelp&) {
      std::printf("%s", app.help("", CLI::AppFormatMode::All).c_str());
      return 0;
    } catch (const CLI::ParseError& e) {
      if (e.get_exit_code() == 0) return app.exit(e);
      return tgpt::ReportError(tgpt::Status::Error(e.what()));
    }
    return run ? run() : 1;
  } catch (const std::bad_alloc&) {
    return tgpt::ReportError(tgpt::Status::Error("out of memory"));
  } catch (const std::exception& e) {
    return tgpt::ReportError(tgpt::Errorf("internal error: {}", e.what()));
  } catch (...) {
    return tgpt::ReportError(tgpt::Status::Error("internal error"));
  }
}
