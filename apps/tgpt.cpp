// tgpt: temporal gradient-domain rendering toolkit, command-line entry point.
//
// Exit codes: 0 on success, 1 on bad input or any failure, with a single line
// "tgpt: error: ..." on stderr. No exception escapes main().
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <exception>
#include <iostream>

#include "apps/cli_util.h"
#include "apps/commands.h"
#include "io/atomic_file.h"
#include "io/exr_io.h"

namespace {

// A command that succeeded but whose report to stdout was lost (a full
// disk, a closed descriptor) failed: its caller did not get what it asked
// for. (A pipe closed by its reader ends the process by SIGPIPE first, as
// for any command-line tool.)
int ExitCode(int code) {
  errno = 0;
  std::cout.flush();
  const bool failed = std::fflush(stdout) != 0 || std::ferror(stdout) || !std::cout.good();
  if (code == 0 && failed) {
    return tgpt::ReportError(tgpt::Errorf("stdout: cannot write: {}",
                                          errno != 0 ? std::strerror(errno) : "write failed"));
  }
  return code;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    tgpt::SetExrThreads(0);  // every command reads or writes EXRs; --threads lowers it
    tgpt::RemoveTemporaryFilesOnSignal();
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
      return ExitCode(0);
    } catch (const CLI::CallForAllHelp&) {
      std::printf("%s", app.help("", CLI::AppFormatMode::All).c_str());
      return ExitCode(0);
    } catch (const CLI::ParseError& e) {
      if (e.get_exit_code() == 0) return app.exit(e);
      return tgpt::ReportError(tgpt::Status::Error(e.what()));
    }
    if (tgpt::Status s = tgpt::CheckNoEmptyValues(app); !s.ok()) return tgpt::ReportError(s);
    return ExitCode(run ? run() : 1);
  } catch (const std::bad_alloc&) {
    return tgpt::ReportError(tgpt::Status::Error("out of memory"));
  } catch (const std::exception& e) {
    return tgpt::ReportError(tgpt::Errorf("internal error: {}", e.what()));
  } catch (...) {
    return tgpt::ReportError(tgpt::Status::Error("internal error"));
  }
}
