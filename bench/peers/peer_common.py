"""What the benchmark scripts share: the machine line written beside every figure
and the cwp-bench-table file (docs/schemas/cwp-bench-table.schema.json)."""
import json
import os
import socket
import subprocess


def machine():
    """'MODEL, N cores, M GiB, OS' of this machine, for the table's caption."""
    model = "unknown CPU"
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    with open("/proc/meminfo") as f:
        kib = int(f.readline().split()[1])
    system = "Linux"
    if os.path.exists("/etc/os-release"):
        with open("/etc/os-release") as f:
            for line in f:
                if line.startswith("PRETTY_NAME="):
                    system = line.split("=", 1)[1].strip().strip('"')
    return f"{model}, {os.cpu_count()} cores, {kib / 2**20:.0f} GiB, {system}"


def twin_environment(threads):
    """The environment of a PyTorch twin process with `threads` threads: OpenBLAS
    at one thread, as cwp sets it (ConfigureThreads, src/cwp/learn/threads.cc;
    OpenBLAS's own pool would otherwise run beside libtorch's, which
    torch.set_num_threads does not reach), OpenMP at `threads`."""
    env = dict(os.environ)
    env.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS=str(threads))
    return env


def write_bench_table(path, title, command, config, header, rows, results):
    """Writes a cwp-bench-table (what `cwp tables` prints) with this machine."""
    table = {"format": "cwp-bench-table", "schema_version": 1, "title": title,
             "machine": machine(), "command": command, "config": config,
             "header": header, "rows": rows, "results": results}
    with open(path, "w") as f:
        json.dump(table, f, indent=1)
        f.write("\n")


def free_port():
    """A TCP port of the loopback nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_ranks(command, processes, rank_args=()):
    """Runs `command` as one process, or as a job of `processes` on the loopback
    (--world-size/--rank/--master, rank_args appended to every rank); the exit codes."""
    if processes == 1:
        return [subprocess.call(list(command))]
    port = free_port()
    ranks = [subprocess.Popen(list(command) + ["--world-size", str(processes), "--rank", str(r),
                                               "--master", f"127.0.0.1:{port}"] + list(rank_args))
             for r in range(processes - 1, -1, -1)]
    return [p.wait() for p in ranks]
