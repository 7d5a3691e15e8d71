#include "cwp/learn/job_channel.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "cwp/core/error.h"
#include "cwp/learn/data_parallel.h"

namespace cwp {
namespace {
using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

std::string AliveKey(int rank) { return "cwp/alive/" + std::to_string(rank); }

// While a process works on its part of a step it posts a counter under
// cwp/alive/RANK every `period_s`, so that rank 0, waiting for that part for
// hours, can tell a process at work from one that is gone (killed, its machine
// down): a counter that has not moved for options.silence_s.
class Heartbeat {
 public:
  Heartbeat(const DataParallelGroup& group, int rank, double period_s)
      : thread_([this, &group, rank, period_s] { Beat(group, AliveKey(rank), period_s); }) {}
  ~Heartbeat() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    thread_.join();
  }
  Heartbeat(const Heartbeat&) = delete;
  Heartbeat& operator=(const Heartbeat&) = delete;

 private:
  void Beat(const DataParallelGroup& group, const std::string& key, double period_s) {
    std::unique_lock<std::mutex> lock(mutex_);
    for (long n = 1; !stop_; ++n) {
      lock.unlock();
      try {
        group.Post(key, std::to_string(n));
      } catch (const std::exception&) {
        // The store is gone: the step's own wait reports it.
      }
      lock.lock();
      wake_.wait_for(lock, std::chrono::duration<double>(period_s), [this] { return stop_; });
    }
  }
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stop_ = false;
  std::thread thread_;  // last: it starts once the members it uses exist
};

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

double JobChannel::Wait(double wait_s) const { return wait_s < 0 ? options_.timeout_s : wait_s; }

int JobChannel::rank() const { return group_->rank(); }
int JobChannel::size() const { return group_->size(); }

std::vector<std::string> JobChannel::GatherToRankZero(const std::string& mine, double wait_s) {
  const int gather = gathers_++;
  if (rank() != 0) {
    std::string message(1, kDelivered);
    message += mine;
    group_->Post(GatherKey(gather, rank()), message);
    return {};
  }
  std::vector<std::string> all{mine};
  for (int r = 1; r < size(); ++r) {
    std::string got = AwaitPart(GatherKey(gather, r), r, Wait(wait_s));
    CWP_THROW_IF(got.empty() || (got[0] != kDelivered && got[0] != kFailed),
                 "distributed job: rank ", r, " sent a malformed message");
    CWP_THROW_IF(got[0] == kFailed, "distributed job: rank ", r, " failed: ", got.substr(1));
    all.push_back(got.substr(1));
  }
  return all;
}

// Polls rather than blocking in the store's wait, so that it can watch rank r's
// heartbeat meanwhile (from every 1 ms up to every 0.25 s: a step of the
// evaluation is short, a training job hours long).
std::string JobChannel::AwaitPart(const std::string& key, int r, double wait_s) const {
  const Clock::time_point start = Clock::now();
  Clock::time_point seen = start, polled = start;
  std::string beat;
  const std::string alive = AliveKey(r), left = "cwp/leave/" + std::to_string(r);
  for (double poll_s = 1e-3;; poll_s = std::min(0.25, 2 * poll_s)) {
    if (group_->Has(key)) return group_->Get(key);
    // A process posts its part (or its failure) before it leaves: look again.
    if (group_->Has(left)) {
      if (group_->Has(key)) return group_->Get(key);
      throw Error("distributed job: rank " + std::to_string(r) +
                  " left the job without its part of the step (it stopped; see its own error)");
    }
    // This process itself paused (stopped, starved) for a while: the beats it
    // missed meanwhile are no evidence against rank r.
    if (SecondsSince(polled) > options_.silence_s / 2) seen = Clock::now();
    polled = Clock::now();
    if (group_->Has(alive)) {
      std::string b = group_->Get(alive);
      if (b != beat) {
        beat = std::move(b);
        seen = Clock::now();
      }
    }
    CWP_THROW_IF(SecondsSince(seen) > options_.silence_s, "distributed job: rank ", r,
                 " has sent no sign of life for ", static_cast<long>(options_.silence_s),
                 " s (stopped, killed or unreachable)");
    CWP_THROW_IF(SecondsSince(start) > wait_s, "distributed job: rank 0 waited ",
                 static_cast<long>(wait_s), " s for rank ", r, "'s part of the step");
    std::this_thread::sleep_for(std::chrono::duration<double>(poll_s));
  }
}

void JobChannel::Fail(const std::string& message) {
  if (rank() == 0) return;
  std::string failed(1, kFailed);
  failed += message;
  group_->Post(GatherKey(gathers_++, rank()), failed);
}

namespace {
std::string ConcludeKey(int conclusion) {
  std::string key = "conclude/";
  key += std::to_string(conclusion);
  return key;
}
}  // namespace

bool JobChannel::RankZeroFailedThisStep() const {
  if (rank() == 0 || !in_step_) return false;
  const std::string key = "cwp/broadcast/" + ConcludeKey(conclusions_);
  return group_->Has(key) && group_->Get(key) != "ok";
}

void JobChannel::Conclude(const std::string& rank_zero_failure, double wait_s) {
  const std::string key = ConcludeKey(conclusions_++);
  const std::string outcome = Broadcast(
      key, rank_zero_failure.empty() ? "ok" : "failed: " + rank_zero_failure, Wait(wait_s));
  CWP_THROW_IF(rank() != 0 && outcome != "ok", "distributed job: rank 0 ", outcome);
}

void JobChannel::Step(const std::function<std::string()>& part,
                      const std::function<void(const std::vector<std::string>&)>& merge,
                      double wait_s) {
  std::string mine;
  try {
    std::unique_ptr<Heartbeat> beat;
    if (rank() != 0)
      beat = std::make_unique<Heartbeat>(*group_, rank(), std::min(5.0, options_.silence_s / 4));
    in_step_ = true;
    mine = part();
    in_step_ = false;
  } catch (const std::exception& e) {
    in_step_ = false;
    // The part's error is the one to report: telling the others may fail too
    // (rank 0's store gone with its process), and must not replace it.
    try {
      if (rank() == 0)
        Conclude(e.what(), wait_s);
      else
        Fail(e.what());
    } catch (const std::exception&) {
    }
    throw;
  }
  if (rank() != 0) {
    GatherToRankZero(mine, wait_s);
    Conclude("", wait_s);  // throws with rank 0's failure
    return;
  }
  try {
    const std::vector<std::string> all = GatherToRankZero(mine, wait_s);
    if (merge) merge(all);
  } catch (const std::exception& e) {
    Conclude(e.what(), wait_s);
    throw;
  }
  Conclude("", wait_s);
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
