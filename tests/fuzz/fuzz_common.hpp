// bboxpred fuzzing — helpers shared by the harnesses (tests/fuzz/README.md).
#pragma once

#include <cerrno>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <string>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace bboxpred_fuzz {

/// BBOXPRED_FUZZ_VERBOSE=1 prints every caught bboxpred::Error (to see why a seed
/// stops early); off while fuzzing.
inline bool verbose() {
  static const bool v = [] {
    const char* e = std::getenv("BBOXPRED_FUZZ_VERBOSE");
    return e && *e && *e != '0';
  }();
  return v;
}
inline void note(const char* what, const std::exception& e) {
  if (verbose()) std::fprintf(stderr, "  %s: Error: %s\n", what, e.what());
}
inline void say(const std::string& what) {
  if (verbose()) std::fprintf(stderr, "  %s\n", what.c_str());
}

/// A file of this process whose content is replaced by each input: the library reads
/// weights from a path (it maps the file), the fuzzer hands over bytes. Made once with
/// mkstemp under /dev/shm, else $TMPDIR, else /tmp. On Linux the name is removed at
/// once and the file is opened through /proc/self/fd/N, so that nothing is left behind
/// even when a crash ends the process; elsewhere the name is removed at exit.
class ScratchFile {
 public:
  static ScratchFile& instance() {
    static ScratchFile f;
    return f;
  }

  /// Replaces the file's content by data[0, size) and returns its path.
  const std::string& write(const std::uint8_t* data, std::size_t size) {
    if (::ftruncate(fd_, 0) != 0) die("ftruncate");
    std::size_t done = 0;
    while (done < size) {
      const ssize_t w = ::pwrite(fd_, data + done, size - done, static_cast<off_t>(done));
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0) die("pwrite");
      done += static_cast<std::size_t>(w);
    }
    return path_;
  }

  ScratchFile(const ScratchFile&) = delete;
  ScratchFile& operator=(const ScratchFile&) = delete;
  ~ScratchFile() {
    if (!name_.empty()) ::unlink(name_.c_str());
    ::close(fd_);
  }

 private:
  ScratchFile() {
    std::string dirs[3] = {"/dev/shm", "", "/tmp"};
    if (const char* t = std::getenv("TMPDIR"); t && *t) dirs[1] = t;
    for (const std::string& dir : dirs) {
      if (dir.empty()) continue;
      std::string tmpl = dir + "/bboxpred-fuzz-XXXXXX";
      fd_ = ::mkstemp(tmpl.data());
      if (fd_ >= 0) {
        name_ = tmpl;
        break;
      }
    }
    if (fd_ < 0) die("mkstemp");
    path_ = name_;
    const std::string proc = "/proc/self/fd/" + std::to_string(fd_);
    const int probe = ::open(proc.c_str(), O_RDONLY);
    if (probe >= 0) {
      ::close(probe);
      ::unlink(name_.c_str());
      name_.clear();
      path_ = proc;
    }
  }

  [[noreturn]] static void die(const char* what) {
    std::fprintf(stderr, "bboxpred fuzz harness: %s failed: %s\n", what, std::strerror(errno));
    std::abort();  // an environment problem, not a finding: stop loudly
  }

  int fd_ = -1;
  std::string name_;  ///< the file's name while it has one
  std::string path_;  ///< what the library is given
};

/// Reads option bytes from the front of an input, then hands over the rest.
struct Bytes {
  const std::uint8_t* data;
  std::size_t size;
  std::uint8_t take() {
    if (!size) return 0;
    --size;
    return *data++;
  }
};

}  // namespace bboxpred_fuzz
