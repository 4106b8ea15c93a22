// The files of `shearstudy snapshot` (snapshot_files.h): the marks it recognises (snapshot_output_problem,
// snapshot.h), replacement of an output in one rename, and the plotting script started with posix_spawn.
#include "engine/cli/snapshot_files.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <stdexcept>

#include <fmt/format.h>

#include "engine/cli/snapshot.h"

extern char** environ;

namespace shearstudy {

namespace snapshot_files {

namespace {

// Up to `size` bytes from the start of the regular file at `path`, opened without following a link or
// blocking on a FIFO; nothing when it cannot be read as such.
std::optional<std::string> first_bytes(const std::string& path, std::size_t size) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) return std::nullopt;
  struct stat info {};
  std::optional<std::string> bytes;
  if (::fstat(fd, &info) == 0 && S_ISREG(info.st_mode)) {
    bytes.emplace(size, '\0');
    std::size_t done = 0;
    while (done < size) {
      const ssize_t n = ::read(fd, bytes->data() + done, size - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;
      done += static_cast<std::size_t>(n);
    }
    bytes->resize(done);
  }
  ::close(fd);
  return bytes;
}

std::uint32_t big_endian_32(std::string_view bytes, std::size_t at) {
  std::uint32_t value = 0;
  for (std::size_t k = 0; k < 4; ++k) value = (value << 8) | static_cast<unsigned char>(bytes[at + k]);
  return value;
}

// Whether a PNG's tEXt chunks before its image data hold "Software" = kPngSoftware. Chunks: a 4-byte length,
// a 4-byte type, the data and a 4-byte CRC (PNG specification, section 5.3).
bool png_has_mark(std::string_view png) {
  constexpr std::string_view signature = "\x89PNG\r\n\x1a\n";
  if (!png.starts_with(signature)) return false;
  const std::string text = fmt::format("Software{}{}", '\0', kPngSoftware);
  for (std::size_t at = signature.size(); at + 8 <= png.size();) {
    const std::size_t length = big_endian_32(png, at);
    const std::string_view type = png.substr(at + 4, 4);
    if (type == "IDAT" || length > png.size() - at - 8) return false;
    if (type == "tEXt" && png.substr(at + 8, length) == text) return true;
    at += 12 + length;
  }
  return false;
}

}  // namespace

std::string temporary_beside(const std::string& path, const std::string& suffix, int& fd) {
  const std::filesystem::path target(path);
  const std::filesystem::path directory = target.parent_path().empty() ? "." : target.parent_path();
  std::error_code ignored;
  std::filesystem::create_directories(directory, ignored);
  std::string name = (directory / fmt::format(".{}.XXXXXX{}", target.filename().string(), suffix)).string();
  fd = ::mkstemps(name.data(), static_cast<int>(suffix.size()));
  if (fd < 0) throw std::runtime_error(fmt::format("cannot write {}: {}", path, std::strerror(errno)));
  ::fchmod(fd, 0644);
  return name;
}

// rename() replaces a name; it never writes through a link at it.
void replace_with(const std::string& temporary, const std::string& path) {
  std::string problem = snapshot_output_problem(path);
  if (problem.empty() && ::rename(temporary.c_str(), path.c_str()) != 0)
    problem = fmt::format("cannot write {}: {}", path, std::strerror(errno));
  if (problem.empty()) return;
  ::unlink(temporary.c_str());
  throw std::runtime_error(problem);
}

void write_output_file(const std::string& path, std::string_view out) {
  int fd = -1;
  const std::string temporary = temporary_beside(path, "", fd);
  bool written = true;
  for (std::size_t done = 0; written && done < out.size();) {
    const ssize_t n = ::write(fd, out.data() + done, out.size() - done);
    if (n < 0 && errno == EINTR) continue;
    written = n > 0;
    if (written) done += static_cast<std::size_t>(n);
  }
  int error = written ? 0 : (errno != 0 ? errno : EIO);
  if (::close(fd) != 0 && error == 0) error = errno;
  if (error != 0) {
    ::unlink(temporary.c_str());
    throw std::runtime_error(fmt::format("cannot write {}: {}", path, std::strerror(error)));
  }
  replace_with(temporary, path);
}

int run_process(const std::vector<std::string>& argv, bool quiet) {
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  if (quiet) {
    posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
  }
  std::fflush(nullptr);
  std::cout.flush();
  pid_t pid = 0;
  const int spawned = posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) return -1;
  int status = 0;
  while (waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

const std::optional<std::string>& cached_matplotlib_python() {
  static const std::optional<std::string> python = find_matplotlib_python();
  return python;
}

}  // namespace snapshot_files

using namespace snapshot_files;

std::string snapshot_output_problem(const std::string& path) {
  struct stat info {};
  if (::lstat(path.c_str(), &info) != 0) {
    if (errno == ENOENT) return {};
    return fmt::format("--out: {}: {}", path, std::strerror(errno));
  }
  if (S_ISLNK(info.st_mode))
    return fmt::format("--out: {} is a symbolic link: snapshot writes only to a plain path, never through a link",
                       path);
  if (S_ISDIR(info.st_mode)) return fmt::format("--out: {} is a directory: name a file prefix", path);
  if (!S_ISREG(info.st_mode)) return fmt::format("--out: {} is not a regular file (a FIFO or a device)", path);
  const bool png = std::filesystem::path(path).extension() == ".png";
  const std::optional<std::string> start = first_bytes(path, png ? 64 * 1024 : kVtpStart.size());
  if (start && (png ? png_has_mark(*start) : *start == kVtpStart)) return {};
  return fmt::format("--out: {} exists and was not written by shearstudy snapshot (no \"{}\" mark): snapshot "
                     "replaces only its own files; move it away or choose another --out",
                     path, png ? "Software: " + std::string(kPngSoftware) : "written by shearstudy snapshot");
}

std::optional<std::string> find_matplotlib_python() {
  // The first python3 on PATH may be one (pyenv, a virtualenv) without matplotlib; Debian's has it when
  // python3-matplotlib is installed.
  for (const char* candidate : {"python3", "/usr/bin/python3"})
    if (run_process({candidate, "-c", "import matplotlib"}, true) == 0) return std::string(candidate);
  return std::nullopt;
}

}  // namespace shearstudy
