// bboxpred — writing an output file without ever damaging an existing one.
#pragma once

#include <bboxpred/error.hpp>

#include <cerrno>
#include <chrono>
#include <climits>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace bboxpred {

/// An output written to a unique temporary file beside its target and renamed over
/// it by commit(), so that a reader sees the old file or the whole new one, never a
/// part. Not committed (an error, an exception, a destroyed object), the temporary
/// is removed and the target is untouched.
///
/// Refused before anything is written, with an Error naming the path: a target that
/// is the same file (device and inode) as one of `inputs`, as the process's standard
/// input or standard error, or as its standard output when that is appended to or not
/// empty (`--output /dev/stdout > out.csv`, an empty file opened for this output, is
/// written); an existing target that is not a regular file, that has no write permission
/// bit (even for root), or that this process may not write (faccessat with AT_EACCESS:
/// its effective user and groups, not "any write bit"); a dangling symlink. A symlink to
/// a regular file is followed: its target is replaced and the link stays. A new file gets
/// mode 0666 less the umask; a replaced one keeps its permission bits (0777), but not
/// its setuid, setgid or sticky bit: the replacement is another program's output.
class AtomicFile {
 public:
  explicit AtomicFile(const std::string& path, const std::vector<std::string>& inputs = {}) : path_(path) {
    target_ = path;
    struct stat st;
    const bool exists = ::stat(path.c_str(), &st) == 0;
    const int statErr = errno;
    struct stat link;
    if (!exists && ::lstat(path.c_str(), &link) == 0 && S_ISLNK(link.st_mode))
      throw Error(path + ": a dangling symlink; refusing to write through it");
    if (!exists && statErr != ENOENT) throw Error(path + ": cannot examine the output: " + std::strerror(statErr));
    if (exists) {
      if (!S_ISREG(st.st_mode)) throw Error(path + ": exists and is not a regular file; refusing to replace it");
      if ((st.st_mode & 0222) == 0) throw Error(path + ": exists and is read-only; refusing to replace it");
      // Renaming over a file needs only the directory's permission: a user could replace
      // a file of another user, which they cannot write, in a directory they can.
      if (::faccessat(AT_FDCWD, path.c_str(), W_OK, AT_EACCESS) != 0) {
        const int err = errno;
        throw Error(path + ": exists and is not writable by this user (" + std::strerror(err) +
                    "); refusing to replace it");
      }
      for (const std::string& in : inputs) {
        struct stat is;
        if (::stat(in.c_str(), &is) == 0 && is.st_dev == st.st_dev && is.st_ino == st.st_ino)
          throw Error(path + ": is the same file as the input '" + in + "'; refusing to overwrite it");
      }
      // /dev/stdin, /dev/stdout, /proc/self/fd/N of a redirected stream resolve to its
      // file (a pipe or a terminal is no regular file, refused above). Replacing the
      // file standard input is read from would lose an input (`< tracks.csv`), that
      // of standard error every later message, and that of standard output what it
      // holds (`>> log`, `1<> file`); `> out.csv`, empty and not appended to, loses
      // nothing and is the file the user asked for.
      for (int fd = 0; fd < 3; ++fd) {
        struct stat ss;
        if (::fstat(fd, &ss) != 0 || ss.st_dev != st.st_dev || ss.st_ino != st.st_ino) continue;
        const int flags = ::fcntl(fd, F_GETFL);
        if (fd != 1 || st.st_size > 0 || (flags != -1 && (flags & O_APPEND)))
          throw Error(path + ": is the file open as this process's " +
                      (fd == 0   ? "standard input"
                       : fd == 2 ? "standard error"
                                 : "standard output, appended to or not empty") +
                      "; refusing to replace it");
      }
      if (::lstat(path.c_str(), &link) == 0 && S_ISLNK(link.st_mode)) {
        char* real = ::realpath(path.c_str(), nullptr);
        if (!real) throw Error(path + ": cannot resolve the symlink: " + std::strerror(errno));
        target_ = real;
        std::free(real);
      }
    }
    const std::size_t slash = target_.rfind('/');
    const std::string dir = slash == std::string::npos ? "" : target_.substr(0, slash + 1);
    const std::string base = slash == std::string::npos ? target_ : target_.substr(slash + 1);
    // Not mkstemp: its mode 0600 would have to be widened by reading the umask, which
    // is not thread-safe; O_CREAT | O_EXCL with 0666 lets the kernel apply it.
    std::mt19937_64 rng(std::random_device{}() ^
                        std::uint64_t(std::chrono::steady_clock::now().time_since_epoch().count()) ^
                        std::uint64_t(::getpid()));
    for (int attempt = 0; fd_ < 0; ++attempt) {
      char suffix[32];
      std::snprintf(suffix, sizeof suffix, ".%012llx.tmp", static_cast<unsigned long long>(rng() & 0xffffffffffffULL));
      tmp_ = dir + "." + base + suffix;
      fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
      if (fd_ < 0 && (errno != EEXIST || attempt > 100))
        throw Error(path + ": cannot create a temporary file in '" + (dir.empty() ? "." : dir) +
                    "': " + std::strerror(errno));
    }
    if (exists && ::fchmod(fd_, st.st_mode & 0777) != 0) {
      const int err = errno;
      discard();
      throw Error(path + ": cannot set the temporary file's mode: " + std::strerror(err));
    }
  }
  ~AtomicFile() { discard(); }
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  /// The temporary file's path, for a caller that must remove it from a signal handler.
  const std::string& temporaryPath() const { return tmp_; }
  /// The file that commit() replaces (a symlink's target).
  const std::string& target() const { return target_; }

  void write(std::string_view data) {
    if (fd_ < 0) throw Error(path_ + ": write after commit");
    while (!data.empty()) {
      const ssize_t n = ::write(fd_, data.data(), data.size());
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) throw Error(path_ + ": write error: " + std::strerror(n < 0 ? errno : EIO));
      data.remove_prefix(static_cast<std::size_t>(n));
    }
  }

  /// Flushes the data to disk and renames the temporary over the target.
  void commit() {
    if (fd_ < 0) throw Error(path_ + ": committed twice");
    if (::fsync(fd_) != 0 && errno != EINVAL) throw Error(path_ + ": cannot flush: " + std::strerror(errno));
    const int fd = fd_;
    fd_ = -1;
    if (::close(fd) != 0) {
      const int err = errno;
      ::unlink(tmp_.c_str());
      throw Error(path_ + ": write error on close: " + std::strerror(err));
    }
    if (std::rename(tmp_.c_str(), target_.c_str()) != 0) {
      const int err = errno;
      ::unlink(tmp_.c_str());
      throw Error(path_ + ": cannot rename the temporary file into place: " + std::strerror(err));
    }
    tmp_.clear();
  }

 private:
  void discard() {
    if (fd_ >= 0) {
      ::close(fd_);
      fd_ = -1;
    }
    if (!tmp_.empty()) {
      ::unlink(tmp_.c_str());
      tmp_.clear();
    }
  }

  std::string path_, target_, tmp_;
  int fd_ = -1;
};

/// Writes `content` to `path` through an AtomicFile.
inline void writeFileAtomic(const std::string& path, std::string_view content,
                            const std::vector<std::string>& inputs = {}) {
  AtomicFile f(path, inputs);
  f.write(content);
  f.commit();
}

}  // namespace bboxpred
