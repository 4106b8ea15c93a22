// The lock file protocol of writer_lock.h.
#include "engine/writer_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <fmt/format.h>

#include "engine/store.h"

namespace shearstudy {

namespace {

// The pid the holder wrote into the lock file, or "" if it cannot be read.
std::string holder_of(int fd) {
  char buffer[32] = {};
  const ssize_t n = ::pread(fd, buffer, sizeof buffer - 1, 0);
  std::string text(buffer, n > 0 ? static_cast<std::size_t>(n) : 0);
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  return text;
}

}  // namespace

WriterLock::WriterLock(const std::string& db_path) : path_(db_path + ".lock") {
  for (;;) {
    fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0)
      throw StoreError(fmt::format("cannot create the lock file '{}' of results store '{}': {}", path_, db_path,
                                   std::strerror(errno)));
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      const int error = errno;
      const std::string holder = holder_of(fd_);
      ::close(fd_);
      fd_ = -1;
      if (error == EWOULDBLOCK)
        throw StoreError(fmt::format("results store '{}' is being written by another `shearstudy run`{}; wait for "
                                     "it to finish (or stop it with Ctrl-C), or use another --db",
                                     db_path, holder.empty() ? "" : fmt::format(" (pid {})", holder)));
      throw StoreError(fmt::format("cannot lock '{}' for results store '{}': {}", path_, db_path, std::strerror(error)));
    }
    struct stat locked {}, named {};
    if (::fstat(fd_, &locked) == 0 && ::stat(path_.c_str(), &named) == 0 && locked.st_dev == named.st_dev &&
        locked.st_ino == named.st_ino)
      break;
    ::close(fd_);  // the holder before us removed the file after we opened it: lock the new one
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd_, 0) == 0) {
    [[maybe_unused]] const ssize_t written = ::write(fd_, pid.data(), pid.size());
  }
}

WriterLock::~WriterLock() {
  ::unlink(path_.c_str());
  ::close(fd_);
}

}  // namespace shearstudy
