// The lock file protocol of writer_lock.h.
#include "engine/store/writer_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include <fmt/format.h>

#include "engine/store/store.h"

namespace shearstudy {

namespace {

// What the holder wrote into the lock file (its pid), "" if it cannot be read.
std::string content_of(int fd) {
  char buffer[64] = {};
  const ssize_t n = ::pread(fd, buffer, sizeof buffer - 1, 0);
  return std::string(buffer, n > 0 ? static_cast<std::size_t>(n) : 0);
}

// A lock file is empty (its maker died before writing) or holds a pid, optionally a space and the command that
// holds it (lower-case letters), and a newline.
bool is_lock_text(const std::string& text) {
  if (text.empty()) return true;
  if (text.back() != '\n') return false;
  const std::size_t digits = text.find_first_not_of("0123456789");
  if (digits == 0) return false;
  if (digits == text.size() - 1) return true;
  if (text[digits] != ' ' || digits + 2 >= text.size()) return false;
  return text.find_first_not_of("abcdefghijklmnopqrstuvwxyz", digits + 1) == text.size() - 1;
}

bool looks_like_lock_file(int fd) {
  struct stat info {};
  if (::fstat(fd, &info) != 0 || info.st_size > 32) return false;
  return is_lock_text(content_of(fd));
}

// Who holds the lock, as the refusal names it: "another `shearstudy merge` (pid 12)", or without the command (a
// lock file of a version that did not record it) "another shearstudy process (pid 12)".
std::string holder_of(int fd) {
  const std::string text = content_of(fd);
  if (!is_lock_text(text) || text.empty()) return "another shearstudy process";
  const std::string line = text.substr(0, text.size() - 1);
  const std::size_t space = line.find(' ');
  if (space == std::string::npos) return fmt::format("another shearstudy process (pid {})", line);
  return fmt::format("another `shearstudy {}` (pid {})", line.substr(space + 1), line.substr(0, space));
}

std::string resolved(const std::string& path) {
  char real[PATH_MAX];
  if (::realpath(path.c_str(), real) == nullptr)
    throw StoreError(fmt::format("cannot resolve the path of results store '{}': {}", path, std::strerror(errno)));
  return real;
}

}  // namespace

std::string writer_lock_path(const std::string& db_path) {
  namespace fs = std::filesystem;
  struct stat link {};
  if (::lstat(db_path.c_str(), &link) == 0) {
    struct stat target {};
    if (S_ISLNK(link.st_mode) && ::stat(db_path.c_str(), &target) != 0)
      throw StoreError(fmt::format("results store '{}' is a symbolic link to a file that does not exist: name the "
                                   "database file itself",
                                   db_path));
    return resolved(db_path) + ".lock";
  }
  // A new database: its directory's real path, and its name.
  const fs::path file(db_path);
  const std::string directory = file.parent_path().empty() ? "." : file.parent_path().string();
  return (fs::path(resolved(directory)) / file.filename()).string() + ".lock";
}

WriterLock::WriterLock(const std::string& db_path, std::string_view command) {
  check_store_location(db_path);
  path_ = writer_lock_path(db_path);
  for (;;) {
    // O_NOFOLLOW: a symbolic link at the lock's name would have the holder write its pid into, and at the end
    // remove, whatever it points to.
    fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
    if (fd_ < 0 && errno == EEXIST) {
      fd_ = ::open(path_.c_str(), O_RDWR | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK);
      if (fd_ < 0 && errno == ENOENT) continue;  // its holder removed it just now
      if (fd_ < 0 && errno == ELOOP)
        throw StoreError(fmt::format("the lock file '{}' of results store '{}' is a symbolic link; a lock file is "
                                     "never opened through one: remove the link",
                                     path_, db_path));
      struct stat info {};
      if (fd_ >= 0 && (::fstat(fd_, &info) != 0 || !S_ISREG(info.st_mode) || !looks_like_lock_file(fd_))) {
        ::close(fd_);
        fd_ = -1;
        throw StoreError(fmt::format("'{}' is in the place of the lock file of results store '{}' and is not one "
                                     "(a lock file holds a pid): it is left as it is; move it away",
                                     path_, db_path));
      }
    }
    if (fd_ < 0)
      throw StoreError(fmt::format("cannot create the lock file '{}' of results store '{}': {}", path_, db_path,
                                   std::strerror(errno)));
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      const int error = errno;
      const std::string holder = holder_of(fd_);
      ::close(fd_);
      fd_ = -1;
      if (error == EWOULDBLOCK)
        throw StoreError(fmt::format("results store '{}' is being written by {}; wait for it to finish (or stop it "
                                     "with Ctrl-C), or use another database",
                                     db_path, holder));
      throw StoreError(fmt::format("cannot lock '{}' for results store '{}': {}", path_, db_path, std::strerror(error)));
    }
    struct stat locked {}, named {};
    if (::fstat(fd_, &locked) == 0 && ::lstat(path_.c_str(), &named) == 0 && locked.st_dev == named.st_dev &&
        locked.st_ino == named.st_ino)
      break;
    ::close(fd_);  // the holder before us removed the file after we opened it: lock the new one
  }
  std::string pid = std::to_string(::getpid());
  if (!command.empty() && is_lock_text(pid + " " + std::string(command) + "\n")) pid += " " + std::string(command);
  pid += "\n";
  if (::ftruncate(fd_, 0) == 0) {
    [[maybe_unused]] const ssize_t written = ::pwrite(fd_, pid.data(), pid.size(), 0);
  }
}

WriterLock::~WriterLock() {
  // Only the file this lock holds: whatever took its name since is someone else's.
  struct stat locked {}, named {};
  if (::fstat(fd_, &locked) == 0 && ::lstat(path_.c_str(), &named) == 0 && locked.st_dev == named.st_dev &&
      locked.st_ino == named.st_ino)
    ::unlink(path_.c_str());
  ::close(fd_);
}

}  // namespace shearstudy
