#pragma once
// Where one process of a data-parallel job stands: how many processes, which one
// this is, and the rendezvous of rank 0 (libtorch's c10d: a TCPStore at
// MASTER_ADDR:MASTER_PORT, collectives over Gloo). The names are torchrun's, so a
// launcher that sets WORLD_SIZE, RANK, MASTER_ADDR and MASTER_PORT (torchrun,
// Slurm through a wrapper, plain SSH) starts cwp as it starts PyTorch; see
// docs/distributed.md.
#include <string>

namespace cwp {

struct DistributedOptions {
  int world_size = 1;        ///< processes in the job; 1: no process group at all
  int rank = 0;              ///< this process, in [0, world_size); rank 0 writes the outputs
  std::string master;        ///< "ADDR:PORT" of rank 0's store (rank 0 listens on PORT)
  double timeout_s = 600.0;  ///< rendezvous and every collective wait at most this [s]
  /// A process that rank 0 waits for and that has sent no sign of life (a
  /// heartbeat every few seconds while it works on a step) for this long is
  /// taken as gone, and the job stops naming it [s].
  double silence_s = 120.0;
  /// BatchNorm's batch statistics over the whole batch (every process's shard),
  /// so the job computes what one process would; false: over each process's
  /// shard (two collectives a step instead of two per BatchNorm layer, and a
  /// different objective: docs/distributed.md).
  bool sync_batchnorm = true;

  bool enabled() const { return world_size > 1; }
  /// "whole batch" or "per shard" (one process: "whole batch"), as outputs record it.
  const char* BatchNormName() const {
    return sync_batchnorm || !enabled() ? "whole batch" : "per shard";
  }
  /// Throws cwp::Error naming the first invalid field (rank outside the world, a
  /// world of several processes without a master, a master without a port).
  void Validate() const;
  /// The master's host and port (Validate first).
  std::string host() const;
  int port() const;
  /// WORLD_SIZE, RANK, MASTER_ADDR and MASTER_PORT when WORLD_SIZE is set (each
  /// checked: a bad value throws cwp::Error naming the variable), else one process.
  static DistributedOptions FromEnvironment();
  /// The commands' --world-size/--rank/--master when world_size > 0, else
  /// FromEnvironment(); validated.
  static DistributedOptions FromFlagsOrEnvironment(int world_size, int rank,
                                                   const std::string& master);
};

}  // namespace cwp
