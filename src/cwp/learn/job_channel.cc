#include "cwp/learn/job_channel.h"

#include "cwp/core/error.h"
#include "cwp/learn/data_parallel.h"

namespace cwp {
namespace {

// A gather's payload is one byte of status, then the process's text.
constexpr char kDelivered = 'D', kFailed = 'F';

std::string GatherKey(int gather, int rank) {
  std::string key = "cwp/gather/";
  key += std::to_string(gather);
  key += '/';
  key += std::to_string(rank);
  return key;
}

}  // namespace

JobChannel::JobChannel(const DistributedOptions& options)
    : options_(options), group_(std::make_unique<DataParallelGroup>(options)) {}

// Rank 0 serves the store: it stays until every other process has left (read
// its last message), or for at most kLeaveWait_s when one is gone without
// leaving (killed), so that no process loses rank 0's last word to a closed
// connection.
constexpr double kLeaveWait_s = 10.0;

JobChannel::~JobChannel() {
  try {
    if (rank() != 0) {
      group_->Post("cwp/leave/" + std::to_string(rank()), "");
      return;
    }
    for (int r = 1; r < size(); ++r) group_->Await("cwp/leave/" + std::to_string(r), kLeaveWait_s);
  } catch (const std::exception&) {
    // A process gone or a store closed at exit: nothing is left to tell.
  }
}

int JobChannel::rank() const { return group_->rank(); }
int JobChannel::size() const { return group_->size(); }

std::vector<std::string> JobChannel::GatherToRankZero(const std::string& mine) {
  const int gather = gathers_++;
  if (rank() != 0) {
    std::string message(1, kDelivered);
    message += mine;
    group_->Post(GatherKey(gather, rank()), message);
    return {};
  }
  std::vector<std::string> all{mine};
  for (int r = 1; r < size(); ++r) {
    std::string got = group_->Await(GatherKey(gather, r), options_.timeout_s);
    CWP_THROW_IF(got.empty() || (got[0] != kDelivered && got[0] != kFailed),
                 "distributed job: rank ", r, " sent a malformed message");
    CWP_THROW_IF(got[0] == kFailed, "distributed job: rank ", r, " failed: ", got.substr(1));
    all.push_back(got.substr(1));
  }
  return all;
}

void JobChannel::Fail(const std::string& message) {
  if (rank() == 0) return;
  std::string failed(1, kFailed);
  failed += message;
  group_->Post(GatherKey(gathers_++, rank()), failed);
}

void JobChannel::Conclude(const std::string& rank_zero_failure) {
  std::string key = "conclude/";
  key += std::to_string(conclusions_++);
  const std::string outcome = Broadcast(
      key, rank_zero_failure.empty() ? "ok" : "failed: " + rank_zero_failure, options_.timeout_s);
  CWP_THROW_IF(rank() != 0 && outcome != "ok", "distributed job: rank 0 ", outcome);
}

void JobChannel::Step(const std::function<std::string()>& part,
                      const std::function<void(const std::vector<std::string>&)>& merge) {
  std::string mine;
  try {
    mine = part();
  } catch (const std::exception& e) {
    if (rank() == 0)
      Conclude(e.what());
    else
      Fail(e.what());
    throw;
  }
  if (rank() != 0) {
    GatherToRankZero(mine);
    Conclude("");  // throws with rank 0's failure
    return;
  }
  try {
    const std::vector<std::string> all = GatherToRankZero(mine);
    if (merge) merge(all);
  } catch (const std::exception& e) {
    Conclude(e.what());
    throw;
  }
  Conclude("");
}

void JobChannel::Agree(const std::string& what, const std::string& value) {
  Step(
      [&] {
        CheckSameAsRankZero(what, value);
        return std::string();
      },
      {});
}

std::string JobChannel::Broadcast(const std::string& key, const std::string& value,
                                  double timeout_s) {
  const std::string k = "cwp/broadcast/" + key;
  if (rank() == 0) {
    group_->Post(k, value);
    return value;
  }
  return group_->Await(k, timeout_s);
}

void JobChannel::CheckSameAsRankZero(const std::string& what, const std::string& value) {
  std::string key = "same/";
  key += std::to_string(checks_++);
  const std::string zero = Broadcast(key, value, options_.timeout_s);
  CWP_THROW_IF(zero != value, "distributed job: rank ", rank(), "'s ", what,
               " differs from rank 0's (every process must run the same job)");
}

}  // namespace cwp
