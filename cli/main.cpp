// bboxpred: predict, evaluate, benchmark and plot PV-LSTM pedestrian box forecasts.
#include "cli.hpp"

#include <algorithm>
#include <csignal>
#include <cstring>
#include <iostream>
#include <iterator>
#include <string>
#include <vector>
#include <new>

#include <unistd.h>

namespace {

// The temporary output of the running command, removed if a signal ends the process.
char temporaryPath[4096];
volatile std::sig_atomic_t temporaryArmed = 0;
// The signals that end a process by default; the guard catches those not ignored.
constexpr int kFatalSignals[] = {SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGXCPU, SIGUSR1, SIGUSR2, SIGALRM};
struct sigaction previous[sizeof kFatalSignals / sizeof kFatalSignals[0]];

extern "C" void removeTemporaryAndDie(int sig) {
  if (temporaryArmed) ::unlink(temporaryPath);
  std::signal(sig, SIG_DFL);
  std::raise(sig);
}

constexpr const char* kFooter = R"(
The input CSVs are in the public repository's layout (columns bounding_box,
future_bounding_box; label / future_label for the 3D attribute task; crossing_true and
label for the 2D JAAD task), cells as Python list literals. Exit status: 0 done, 1 bad input (the message names the file, row and
column), 2 bad command line, 3 an internal error (a bug: please report it). bboxpred
COMMAND --help shows a command's options.)";

}  // namespace

namespace bboxpred::cli {

TemporaryGuard::TemporaryGuard(const AtomicFile& f) {
  const std::string& p = f.temporaryPath();
  if (p.size() >= sizeof temporaryPath) return;  // too long to record: a signal leaves it behind
  std::memcpy(temporaryPath, p.c_str(), p.size() + 1);
  temporaryArmed = 1;
  struct sigaction act {};
  act.sa_handler = removeTemporaryAndDie;
  sigemptyset(&act.sa_mask);
  for (std::size_t i = 0; i < std::size(kFatalSignals); ++i) {
    sigaction(kFatalSignals[i], nullptr, &previous[i]);
    // A signal the parent ignores (nohup, a background job) stays ignored.
    if (previous[i].sa_handler != SIG_IGN) sigaction(kFatalSignals[i], &act, nullptr);
  }
}

TemporaryGuard::~TemporaryGuard() {
  for (std::size_t i = 0; i < std::size(kFatalSignals); ++i) sigaction(kFatalSignals[i], &previous[i], nullptr);
  temporaryArmed = 0;
}

}  // namespace bboxpred::cli

namespace {

namespace cli = bboxpred::cli;
using cli::shown;  // every line to standard error: control characters as '?'

// The program's name in its messages ("bboxpred COMMAND" once a command is known), and
// the exits that report through it.
struct Exit {
  std::string name = "bboxpred";

  // `status`, or 1 when standard output could not be written.
  int flushed(int status) const {
    std::cout.flush();
    if (std::cout) return status;
    std::cerr << name << ": error: cannot write to standard output\n";
    return status ? status : 1;
  }
  int usage(const std::string& what) const {
    std::cerr << name << ": usage error: " << shown(what) << "\n(" << name << " --help shows the options)\n";
    return 2;
  }
};

// The command line's faults CLI11 does not report, before it parses: `--opt=` (CLI11
// reads it as `--opt` and takes the next argument as its value), and --version after a
// command. A usage error's status, or -1.
int preParse(int argc, char** argv, const std::vector<cli::Command>& commands, Exit& report) {
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.size() > 3 && a.rfind("--", 0) == 0 && a.back() == '=' && a.find('=') == a.size() - 1) {
      for (const auto& c : commands)
        if (c.app->get_name() == argv[1]) report.name = "bboxpred " + c.app->get_name();
      return report.usage(a.substr(0, a.size() - 1) + ": needs a non-empty value");
    }
  }
  // After a command, its own missing options would be reported first.
  const bool inCommand = argc > 1 && std::any_of(commands.begin(), commands.end(), [&](const cli::Command& c) {
                           return c.app->get_name() == argv[1];
                         });
  if (inCommand && std::any_of(argv + 2, argv + argc, [](const char* a) { return std::string(a) == "--version"; })) {
    report.name = "bboxpred " + std::string(argv[1]);
    return report.usage("--version is an option of bboxpred itself (bboxpred --version)");
  }
  return -1;
}

// CLI11's refusal of the command line, as a usage error of the command it names.
int parseError(const CLI::ParseError& e, const CLI::App& app, int argc, char** argv,
               const std::vector<cli::Command>& commands, Exit& report) {
  for (const auto& c : commands)
    if (c.app->parsed()) report.name = "bboxpred " + c.app->get_name();
  if (report.name == "bboxpred" && argc < 2) {
    std::cerr << app.help();
    return 2;
  }
  if (report.name == "bboxpred" && argv[1][0] != '-')
    return report.usage("unknown command '" + std::string(argv[1]) + "' (predict, evaluate, bench, plot)");
  // CLI11's words for an option given twice: "--x: At Most 1 required but received 2".
  std::string what = e.what();
  const std::string atMost = "At Most 1 required but received ";
  if (const auto at = what.find(atMost); at != std::string::npos)
    what = what.substr(0, at) + "given " + what.substr(at + atMost.size()) + " times (once at most)";
  return report.usage(what);
}

// Parses the command line and runs the command it names.
int run(CLI::App& app, int argc, char** argv, const std::vector<cli::Command>& commands, Exit& report) {
  if (const int status = preParse(argc, argv, commands, report); status >= 0) return status;
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    for (const auto& c : commands)
      if (c.app->parsed()) return report.flushed((std::cout << c.app->help("bboxpred"), 0));
    return report.flushed((std::cout << app.help(), 0));
  } catch (const CLI::CallForAllHelp&) {
    return report.flushed((std::cout << app.help("", CLI::AppFormatMode::All), 0));
  } catch (const CLI::CallForVersion& e) {
    return report.flushed((std::cout << e.what() << "\n", 0));
  } catch (const CLI::ParseError& e) {
    return parseError(e, app, argc, argv, commands, report);
  }
  for (const auto& c : commands)
    if (c.app->parsed()) {
      report.name = "bboxpred " + c.app->get_name();
      return report.flushed(c.run());
    }
  return report.usage("no command");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("bboxpred: predict, evaluate, benchmark, plot and replay PV-LSTM pedestrian box forecasts", "bboxpred");
  app.footer(kFooter);
  app.require_subcommand(1);
  const std::vector<cli::Command> commands = {cli::addPredict(app), cli::addEvaluate(app), cli::addBench(app),
                                              cli::addPlot(app), cli::addReplay(app)};
  // A flag given twice is an error, as every other option is (CLI11 takes the last).
  for (const auto& c : commands)
    for (CLI::Option* o : c.app->get_options([](const CLI::Option* o) { return o->get_expected_min() == 0; }))
      if (o->get_name() != "--help") o->multi_option_policy(CLI::MultiOptionPolicy::Throw);
  app.set_help_all_flag("--help-all", "this help with every command's options");
  app.set_version_flag("--version", "bboxpred " BBOXPRED_VERSION, "the program's version");
  // A closed standard output (`| head`) is an error to report, not a signal to die of.
  std::signal(SIGPIPE, SIG_IGN);
  // Likewise a file-size limit (ulimit -f): the write fails with EFBIG and is reported.
  std::signal(SIGXFSZ, SIG_IGN);
  Exit report;
  try {
    return run(app, argc, argv, commands, report);
  } catch (const cli::UsageError& e) {
    return report.usage(e.what());
  } catch (const bboxpred::Error& e) {
    std::cerr << report.name << ": error: " << shown(e.what()) << "\n";
    return 1;
  } catch (const std::bad_alloc&) {
    std::cerr << report.name << ": error: out of memory\n";
    return 1;
  } catch (const std::exception& e) {  // a bug: the library throws only bboxpred::Error
    std::cerr << report.name << ": internal error: " << shown(e.what()) << "\n";
    return 3;
  }
}
