// Reading a study file from disk: a regular file of bounded size, JSON without repeated keys or deep nesting,
// then parse_study() (study.h declares load_study_file).
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "engine/study/study.h"
#include "engine/study/value_rules.h"

namespace shearstudy {

using study_values::json;
using study_values::pointer;

namespace {

// The largest study file read: a study is a few kilobytes; this bounds what a mistaken path (a log, a device,
// /dev/zero) can make the parser hold.
constexpr std::size_t kMaxStudyFileBytes = std::size_t{16} << 20;

// The text of a study file, or why it cannot be read. The file is opened with O_NONBLOCK, so that a FIFO is
// refused rather than waited on, and must be a regular file of at most kMaxStudyFileBytes.
std::optional<std::string> read_study_text(const std::string& path, std::string& text) {
  const auto cannot = [&](const std::string& why) { return fmt::format("cannot read study file \"{}\": {}", path, why); };
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC | O_NOCTTY);
  if (fd < 0) {
    switch (errno) {
      case ENOENT: {
        struct stat link {};
        if (::lstat(path.c_str(), &link) == 0 && S_ISLNK(link.st_mode))
          return cannot("it is a symbolic link to a file that does not exist");
        return cannot("no such file");
      }
      case ELOOP: return cannot("its symbolic links form a loop (or are nested too deep)");
      case EACCES: return cannot("permission denied");
      case ENOTDIR: return cannot("a component of the path is not a directory");
      case EISDIR: return cannot("it is a directory");
      default: return cannot(std::strerror(errno));
    }
  }
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat info {};
  if (::fstat(fd, &info) != 0) return cannot(std::strerror(errno));
  if (S_ISDIR(info.st_mode)) return cannot("it is a directory");
  if (!S_ISREG(info.st_mode))
    return cannot(S_ISFIFO(info.st_mode)  ? "it is a FIFO, not a regular file"
                  : S_ISCHR(info.st_mode) ? "it is a character device, not a regular file"
                  : S_ISBLK(info.st_mode) ? "it is a block device, not a regular file"
                  : S_ISSOCK(info.st_mode) ? "it is a socket, not a regular file"
                                           : "it is not a regular file");
  const auto too_large = [&] {
    return cannot(fmt::format("it is larger than {} MiB, the most a study file may hold", kMaxStudyFileBytes >> 20));
  };
  if (static_cast<std::uintmax_t>(info.st_size) > kMaxStudyFileBytes) return too_large();
  // Read to the end, not to st_size: the file may grow while it is read, and /proc files report size 0.
  text.clear();
  char buffer[65536];
  for (;;) {
    const ssize_t n = ::read(fd, buffer, sizeof buffer);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return cannot(std::strerror(errno));
    if (n == 0) break;
    text.append(buffer, static_cast<std::size_t>(n));
    if (text.size() > kMaxStudyFileBytes) return too_large();
  }
  return std::nullopt;
}

}  // namespace

StudyParseResult load_study_file(const std::string& path) {
  StudyParseResult result;
  std::string text;
  if (const auto problem = read_study_text(path, text)) {
    result.errors.push_back({"", *problem});
    return result;
  }
  json document;
  // While parsing: refuse a key that appears twice in one object (nlohmann would keep the last silently) and
  // nesting deeper than any study needs (a pathological file would otherwise exhaust the stack later).
  constexpr std::size_t kMaxDepth = 64;
  struct Frame {
    bool object;
    std::string path;
    std::set<std::string> keys;
    std::string last_key;
    std::size_t elements = 0;
  };
  std::vector<Frame> frames;
  std::optional<StudyError> structure_error;
  const json::parser_callback_t check_structure = [&](int, json::parse_event_t event, json& parsed) {
    using E = json::parse_event_t;
    if (structure_error) return false;
    switch (event) {
      case E::object_start:
      case E::array_start: {
        std::string path;
        if (!frames.empty())
          path = frames.back().object ? pointer(frames.back().path, frames.back().last_key)
                                      : pointer(frames.back().path, frames.back().elements);
        if (frames.size() >= kMaxDepth) {
          structure_error = StudyError{"", fmt::format("nested deeper than {} levels", kMaxDepth)};
          throw std::length_error("too deep");
        }
        frames.push_back({event == E::object_start, path, {}, {}, 0});
        return true;
      }
      case E::key: {
        Frame& frame = frames.back();
        const std::string key = parsed.get<std::string>();
        if (!frame.keys.insert(key).second) {
          structure_error = StudyError{pointer(frame.path, key), "the key appears twice in this object"};
          throw std::length_error("duplicate key");
        }
        frame.last_key = key;
        return true;
      }
      case E::object_end:
      case E::array_end:
        frames.pop_back();
        if (!frames.empty() && !frames.back().object) ++frames.back().elements;
        return true;
      case E::value:
        if (!frames.empty() && !frames.back().object) ++frames.back().elements;
        return true;
    }
    return true;
  };
  try {
    document = json::parse(text, check_structure);
  } catch (const std::length_error&) {
    if (structure_error && structure_error->message.starts_with("nested"))
      structure_error->message = fmt::format("invalid JSON in \"{}\": {}", path, structure_error->message);
    result.errors.push_back(*structure_error);
    return result;
  } catch (const json::exception& e) {
    // Drop nlohmann's "[json.exception.parse_error.101] " tag; keep "parse error at line L, column C: ...".
    std::string what = e.what();
    if (const auto tag_end = what.find("] "); what.starts_with("[json.exception.") && tag_end != std::string::npos)
      what = what.substr(tag_end + 2);
    result.errors.push_back({"", fmt::format("invalid JSON in \"{}\": {}", path, what)});
    return result;
  }
  return parse_study(document);
}

}  // namespace shearstudy
