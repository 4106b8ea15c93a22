// One writer per results store. Two `run`s on one database would each take the other's running runs for
// what a killed process left (recover_stale_runs) and run them twice, so a `run` (one process or MPI rank 0)
// holds an exclusive flock(2) on "<db>.lock" while it writes, and a second one is refused. The kernel drops
// the lock when its holder dies, even by kill -9, so no stale lock outlives a crash. The holder writes its
// pid into the file for the refusal's message and removes the file as it lets go; a taker checks that the
// file it locked is still the one at the path, so that the removal races no one.
#pragma once

#include <string>

namespace shearstudy {

class WriterLock {
 public:
  // Throws StoreError naming the database when another process holds the lock, or the file cannot be made.
  explicit WriterLock(const std::string& db_path);
  ~WriterLock();
  WriterLock(const WriterLock&) = delete;
  WriterLock& operator=(const WriterLock&) = delete;

 private:
  std::string path_;
  int fd_ = -1;
};

}  // namespace shearstudy
