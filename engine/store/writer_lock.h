// One writer per results store. Two `run`s on one database would each take the other's running runs for
// what a killed process left (recover_stale_runs) and run them twice, so a `run` (one process or MPI rank 0)
// holds an exclusive flock(2) on "<db>.lock" while it writes, and a second one is refused. The kernel drops
// the lock when its holder dies, even by kill -9, so no stale lock outlives a crash.
// Every path to one database takes the same lock: the lock file sits beside the database's real path
// (symbolic links resolved), and a database with more than one hard link is refused (check_store_location).
// The lock file is never opened through a symbolic link, and a file at its name that is not a lock file is
// refused, not overwritten. The holder writes its pid and its command ("123 merge") into the file for the
// refusal's message ("being written by another `shearstudy merge` (pid 123)") and removes the
// file as it lets go, if it is still the one it locked; a taker checks that the file it locked is still the one
// at the path, so that the removal races no one.
#pragma once

#include <string>
#include <string_view>

namespace shearstudy {

class WriterLock {
 public:
  // Checks the database path first (check_store_location), so that a bad path is reported as such. Throws
  // StoreError naming the database when another process holds the lock, or the lock file cannot be made.
  // `command`: what holds the lock, as a refused second writer names it (lower-case letters: run, merge, refine).
  explicit WriterLock(const std::string& db_path, std::string_view command = "run");
  ~WriterLock();
  WriterLock(const WriterLock&) = delete;
  WriterLock& operator=(const WriterLock&) = delete;

  // The lock file's path: "<the database's real path>.lock".
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
};

// The lock file of a database path, as WriterLock takes it. Throws StoreError if the path cannot be resolved.
std::string writer_lock_path(const std::string& db_path);

}  // namespace shearstudy
