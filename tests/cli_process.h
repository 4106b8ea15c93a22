// Running the real shearstudy binary from a test, and what a directory holds before and after, byte for byte:
// the tools of the tests that check a command through its exit status, its messages and the files it leaves.
#pragma once

#include <fcntl.h>
#include <grp.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#ifndef SHEARSTUDY_BINARY
#error "SHEARSTUDY_BINARY must name the shearstudy executable (CMake defines it)"
#endif

namespace shearstudy::testing_cli {

namespace fs = std::filesystem;

inline std::string read_file(const fs::path& path) {
  std::ifstream file(path, std::ios::binary);
  std::ostringstream text;
  text << file.rdbuf();
  return text.str();
}

inline void write_file(const fs::path& path, const std::string& text) {
  std::ofstream file(path, std::ios::binary);
  file << text;
  if (!file) throw std::runtime_error("cannot write " + path.string());
}

inline std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream stream(text);
  for (std::string line; std::getline(stream, line);) lines.push_back(line);
  return lines;
}

struct ProcessResult {
  int status = -1;  // the exit status, or 128 + the signal that ended the process
  std::string out, err;
};

struct ProcessLimits {
  unsigned alarm_s = 60;                 // SIGALRM ends a command that would hang or start a long job by mistake
  rlim_t address_space = RLIM_INFINITY;  // RLIMIT_AS: a command that would read without bound fails instead
  rlim_t file_size = RLIM_INFINITY;      // RLIMIT_FSIZE (ulimit -f): a write that crosses it fails
  std::optional<uid_t> user{};           // run as this user (and its group of the same number); root only
};

// Runs the binary with `args` in `cwd`, stdin from /dev/null. stdout and stderr go to files beside `cwd`, not
// in it, so that they do not change what the test compares.
inline ProcessResult run_binary(const std::vector<std::string>& args, const fs::path& cwd,
                                const ProcessLimits& limits = {}) {
  const fs::path out_path = cwd.string() + ".stdout", err_path = cwd.string() + ".stderr";
  std::vector<std::string> argv_text{SHEARSTUDY_BINARY};
  argv_text.insert(argv_text.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& arg : argv_text) argv.push_back(arg.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    // Only async-signal-safe calls between fork and exec.
    const int in = ::open("/dev/null", O_RDONLY);
    const int out = ::open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (in < 0 || out < 0 || err < 0 || ::chdir(cwd.c_str()) != 0) ::_exit(126);
    ::dup2(in, STDIN_FILENO);
    ::dup2(out, STDOUT_FILENO);
    ::dup2(err, STDERR_FILENO);
    if (limits.address_space != RLIM_INFINITY) {
      const struct rlimit limit {limits.address_space, limits.address_space};
      if (::setrlimit(RLIMIT_AS, &limit) != 0) ::_exit(126);
    }
    if (limits.file_size != RLIM_INFINITY) {
      const struct rlimit limit {limits.file_size, limits.file_size};
      if (::setrlimit(RLIMIT_FSIZE, &limit) != 0) ::_exit(126);
    }
    if (limits.user) {
      const gid_t group = static_cast<gid_t>(*limits.user);
      if (::setgroups(1, &group) != 0 || ::setgid(group) != 0 || ::setuid(*limits.user) != 0) ::_exit(126);
    }
    ::alarm(limits.alarm_s);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  int wait_status = 0;
  ::waitpid(pid, &wait_status, 0);
  ProcessResult result;
  result.status = WIFEXITED(wait_status) ? WEXITSTATUS(wait_status) : 128 + WTERMSIG(wait_status);
  result.out = read_file(out_path);
  result.err = read_file(err_path);
  return result;
}

// Every entry under `root`, by relative path: a file's mode and bytes, a symbolic link's target, a
// directory, FIFO or other file by its type. Links are not followed (a loop of them is just two links).
inline void add_directory_state(const fs::path& root, const fs::path& directory,
                                std::map<std::string, std::string>& state) {
  for (const auto& entry : fs::directory_iterator(directory)) {
    const std::string name = entry.path().lexically_relative(root).string();
    struct stat info {};
    if (::lstat(entry.path().c_str(), &info) != 0) {
      state[name] = "<vanished>";
      continue;
    }
    const std::string mode = std::to_string(info.st_mode & 07777);
    if (S_ISLNK(info.st_mode)) {
      state[name] = "link -> " + fs::read_symlink(entry.path()).string();
    } else if (S_ISDIR(info.st_mode)) {
      state[name] = "<directory " + mode + ">";
      add_directory_state(root, entry.path(), state);
    } else if (S_ISREG(info.st_mode)) {
      state[name] = "file " + mode + ": " + read_file(entry.path());
    } else {
      state[name] = "<special " + mode + ">";
    }
  }
}

inline std::map<std::string, std::string> directory_state(const fs::path& root) {
  std::map<std::string, std::string> state;
  add_directory_state(root, root, state);
  return state;
}

// What differs between two directory_state()s, one line per entry: "NAME was created", "changed", "removed".
inline std::vector<std::string> changes(const std::map<std::string, std::string>& before,
                                        const std::map<std::string, std::string>& after) {
  std::vector<std::string> changed;
  for (const auto& [name, content] : after) {
    const auto old = before.find(name);
    if (old == before.end()) changed.push_back(name + " was created");
    else if (old->second != content) changed.push_back(name + " changed");
  }
  for (const auto& [name, content] : before)
    if (!after.contains(name)) changed.push_back(name + " was removed");
  return changed;
}

}  // namespace shearstudy::testing_cli
