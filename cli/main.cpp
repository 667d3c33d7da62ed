// bboxpred: predict, evaluate, benchmark and plot PV-LSTM pedestrian box forecasts.
#include "cli.hpp"

#include <algorithm>
#include <csignal>
#include <cstring>
#include <iostream>
#include <iterator>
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

int main(int argc, char** argv) {
  namespace cli = bboxpred::cli;
  using cli::shown;  // every line to standard error: control characters as '?'
  CLI::App app("bboxpred: predict, evaluate, benchmark, plot and replay PV-LSTM pedestrian box forecasts", "bboxpred");
  app.footer(kFooter);
  app.require_subcommand(1);
  const cli::Command commands[] = {cli::addPredict(app), cli::addEvaluate(app), cli::addBench(app), cli::addPlot(app), cli::addReplay(app)};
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
  std::string name = "bboxpred";
  const auto flushed = [&](int status) {
    std::cout.flush();
    if (std::cout) return status;
    std::cerr << name << ": error: cannot write to standard output\n";
    return status ? status : 1;
  };
  const auto usage = [&](const std::string& what) {
    std::cerr << name << ": usage error: " << shown(what) << "\n(" << name << " --help shows the options)\n";
    return 2;
  };
  try {
    // CLI11 reads `--opt=` as `--opt` and takes the next argument as its value.
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a.size() > 3 && a.rfind("--", 0) == 0 && a.back() == '=' && a.find('=') == a.size() - 1) {
        for (const auto& c : commands)
          if (c.app->get_name() == argv[1]) name = "bboxpred " + c.app->get_name();
        return usage(a.substr(0, a.size() - 1) + ": needs a non-empty value");
      }
    }
    // After a command, its own missing options would be reported first.
    const bool inCommand = argc > 1 && std::any_of(std::begin(commands), std::end(commands), [&](const cli::Command& c) {
                             return c.app->get_name() == argv[1];
                           });
    if (inCommand && std::any_of(argv + 2, argv + argc, [](const char* a) { return std::string(a) == "--version"; })) {
      name = "bboxpred " + std::string(argv[1]);
      return usage("--version is an option of bboxpred itself (bboxpred --version)");
    }
    try {
      app.parse(argc, argv);
    } catch (const CLI::CallForHelp&) {
      for (const auto& c : commands)
        if (c.app->parsed()) return flushed((std::cout << c.app->help("bboxpred"), 0));
      return flushed((std::cout << app.help(), 0));
    } catch (const CLI::CallForAllHelp&) {
      return flushed((std::cout << app.help("", CLI::AppFormatMode::All), 0));
    } catch (const CLI::CallForVersion& e) {
      return flushed((std::cout << e.what() << "\n", 0));
    } catch (const CLI::ParseError& e) {
      for (const auto& c : commands)
        if (c.app->parsed()) name = "bboxpred " + c.app->get_name();
      if (name == "bboxpred" && argc < 2) {
        std::cerr << app.help();
        return 2;
      }
      if (name == "bboxpred" && argv[1][0] != '-')
        return usage("unknown command '" + std::string(argv[1]) + "' (predict, evaluate, bench, plot)");
      // CLI11's words for an option given twice: "--x: At Most 1 required but received 2".
      std::string what = e.what();
      const std::string atMost = "At Most 1 required but received ";
      if (const auto at = what.find(atMost); at != std::string::npos)
        what = what.substr(0, at) + "given " + what.substr(at + atMost.size()) + " times (once at most)";
      return usage(what);
    }
    for (const auto& c : commands)
      if (c.app->parsed()) {
        name = "bboxpred " + c.app->get_name();
        return flushed(c.run());
      }
    return usage("no command");
  } catch (const cli::UsageError& e) {
    return usage(e.what());
  } catch (const bboxpred::Error& e) {
    std::cerr << name << ": error: " << shown(e.what()) << "\n";
    return 1;
  } catch (const std::bad_alloc&) {
    std::cerr << name << ": error: out of memory\n";
    return 1;
  } catch (const std::exception& e) {  // a bug: the library throws only bboxpred::Error
    std::cerr << name << ": internal error: " << shown(e.what()) << "\n";
    return 3;
  }
}
