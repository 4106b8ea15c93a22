// The message layer of the MPI transport (mpi_transport.cpp): MessagePack messages under one tag, sent without
// blocking from buffers that live until the send completes, and received as they arrive. Called by one thread per
// rank (MPI_THREAD_FUNNELED). Included only with -DSHEARSTUDY_MPI=ON.
#pragma once

#include <mpi.h>

#include <climits>
#include <cstdint>
#include <iterator>
#include <list>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace shearstudy::mpi {

// One tag for every message: MPI orders messages between two ranks only within a tag.
inline constexpr int kTag = 1;

class Channel {
 public:
  Channel() = default;
  Channel(const Channel&) = delete;
  Channel& operator=(const Channel&) = delete;

  void send(int to, const nlohmann::json& message) {
    Outgoing& out = pending_.emplace_back();
    out.bytes = nlohmann::json::to_msgpack(message);
    if (out.bytes.size() > static_cast<std::size_t>(INT_MAX)) {
      pending_.pop_back();
      throw std::length_error(fmt::format("a '{}' message of {} bytes is larger than one MPI message may be",
                                          message.value("k", std::string()), out.bytes.size()));
    }
    MPI_Isend(out.bytes.data(), static_cast<int>(out.bytes.size()), MPI_BYTE, to, kTag, MPI_COMM_WORLD,
              &out.request);
    progress();
  }

  // The next message that has arrived, with its sender; nothing if none has.
  std::optional<std::pair<int, nlohmann::json>> receive() {
    int arrived = 0;
    MPI_Status status;
    MPI_Iprobe(MPI_ANY_SOURCE, kTag, MPI_COMM_WORLD, &arrived, &status);
    if (!arrived) return std::nullopt;
    int count = 0;
    MPI_Get_count(&status, MPI_BYTE, &count);
    std::vector<std::uint8_t> bytes(static_cast<std::size_t>(count));
    // Only this thread receives, so the probed message is the one received.
    MPI_Recv(bytes.data(), count, MPI_BYTE, status.MPI_SOURCE, kTag, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
    return std::make_pair(status.MPI_SOURCE, nlohmann::json::from_msgpack(bytes));
  }

  // Frees the buffers of sends that have completed.
  void progress() {
    for (auto it = pending_.begin(); it != pending_.end();) {
      int done = 0;
      MPI_Test(&it->request, &done, MPI_STATUS_IGNORE);
      it = done ? pending_.erase(it) : std::next(it);
    }
  }

  // Waits for every send: call when the receivers are known to receive them.
  void flush() {
    for (Outgoing& out : pending_) MPI_Wait(&out.request, MPI_STATUS_IGNORE);
    pending_.clear();
  }

 private:
  struct Outgoing {
    std::vector<std::uint8_t> bytes;
    MPI_Request request = MPI_REQUEST_NULL;
  };
  std::list<Outgoing> pending_;  // a list: a buffer must not move while MPI reads it
};

}  // namespace shearstudy::mpi
