"""Runs command lines of the real CLI on hostile files, each in a process of its own, and reports how
each ended: exit code, standard error, peak memory beyond the start, wall time.

A server process imports the package (and PyTorch) once; for every run it forks a child, which
sets a memory limit (address space) and a CPU-time limit, runs `transvisdrone.cli.main(argv)` and
exits with its code. The parent reads the child's peak resident memory from `wait4`. A fork costs
milliseconds where a fresh interpreter costs seconds, so a fuzzer can afford thousands of runs.

    with HostileRunner() as runner:
        outcome = runner.run(["info", "--weights", "evil.safetensors"])
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import pkgutil
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

#: Address space a child may add to the server's before allocations fail (a guard for the suite;
#: the bound that tests assert, `Outcome.peak_mb`, is far lower).
ADDRESS_SPACE_MARGIN = 3 << 30
#: CPU seconds and wall seconds a child may take.
CPU_SECONDS = 60
WALL_SECONDS = 90


#: Modules the entry points import beyond the package's own, loaded by the server before it forks.
PRELOADED = ("torch", "cv2", "numpy", "safetensors.torch", "yaml", "tqdm")


@dataclass(frozen=True)
class Outcome:
    """How one run ended. `peak_mb`: peak resident memory beyond the server's at the fork, in MB."""

    argv: tuple[str, ...]
    exit_code: int
    stderr: str
    peak_mb: float
    seconds: float
    timed_out: bool

    def problems(self, *named_files: str) -> list[str]:
        """What makes this run not a clean refusal: exit 2, one line naming one of `named_files`, no traceback."""
        lines = self.stderr.strip().splitlines()
        found = []
        if self.timed_out:
            found.append(f"killed after {self.seconds:.0f} s")
        if self.exit_code != 2:
            found.append(f"exit {self.exit_code}")
        if len(lines) != 1:
            found.append(f"{len(lines)} lines on stderr")
        if "Traceback" in self.stderr:
            found.append("a traceback")
        if lines and (": error: " not in lines[-1] or not any(name in lines[-1] for name in named_files)):
            found.append("the error does not name the file")
        if "MemoryError" in self.stderr:
            found.append("refused only by the memory limit")
        return found


def _child(argv: list[str], stderr_path: str, start_path: str) -> None:
    """In the forked child: limits, stderr to a file, the CLI, `os._exit` with its code."""
    Path(start_path).write_text(str(_rss_kb()))
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    current = _vm_size()
    limit = current + ADDRESS_SPACE_MARGIN
    if hard == resource.RLIM_INFINITY or limit < hard:
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    resource.setrlimit(resource.RLIMIT_CPU, (CPU_SECONDS, CPU_SECONDS + 5))
    fd = os.open(stderr_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.dup2(fd, 2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    code = 1
    try:
        import torch

        torch.set_num_threads(1)
        from transvisdrone.cli import main

        code = main(argv)
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else 1
    except BaseException:  # noqa: BLE001 - what escapes main is exactly what the tests look for
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        sys.stderr.flush()
        os._exit(code)


def _vm_size() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def _rss_kb() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def _run_one(argv: list[str], scratch: Path) -> dict:
    stderr_path, start_path = scratch / "stderr.txt", scratch / "start-rss.txt"
    start_path.unlink(missing_ok=True)
    start = time.monotonic()
    pid = os.fork()
    if pid == 0:
        _child(argv, str(stderr_path), str(start_path))
    timed_out = False
    while True:
        done, status, usage = os.wait4(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() - start > WALL_SECONDS:
            os.kill(pid, 9)
            _, status, usage = os.wait4(pid, 0)
            timed_out = True
            break
        time.sleep(0.002)
    code = os.waitstatus_to_exitcode(status)
    base_kb = int(start_path.read_text()) if start_path.exists() else 0
    return {"exit_code": code, "stderr": stderr_path.read_text(errors="replace") if stderr_path.exists() else "",
            "peak_mb": max(0, usage.ru_maxrss - base_kb) / 1024, "seconds": time.monotonic() - start,
            "timed_out": timed_out or code in (-9, -24)}


def serve() -> None:
    """The server loop: one JSON list of arguments a line on stdin, one JSON outcome a line on stdout."""
    from transvisdrone.threads import prefer_passive_wait

    prefer_passive_wait()
    import transvisdrone

    for module in PRELOADED:  # imported once here, so that forks start warm
        importlib.import_module(module)
    for info in pkgutil.walk_packages(transvisdrone.__path__, "transvisdrone."):
        if info.name.endswith("__main__"):
            continue
        with contextlib.suppress(ImportError):  # optional extras (ONNX export) may be absent
            importlib.import_module(info.name)
    from transvisdrone.cli import build_parser

    build_parser()
    scratch = Path(sys.argv[2])
    for line in sys.stdin:
        result = _run_one(json.loads(line), scratch)
        sys.stdout.write(json.dumps(result) + "\n")
        sys.stdout.flush()


class HostileRunner:
    """The client: starts the server, sends it command lines, and stops it on exit."""

    def __init__(self, scratch: Path) -> None:
        scratch.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join(sys.path)}
        self.process = subprocess.Popen([sys.executable, __file__, "--serve", str(scratch)], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, text=True, env=env)
        self.runs = 0

    def run(self, argv: list[str]) -> Outcome:
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write(json.dumps(argv) + "\n")
        self.process.stdin.flush()
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError("the hostile-file server stopped")
        self.runs += 1
        return Outcome(argv=tuple(argv), **json.loads(line))

    def close(self) -> None:
        if self.process.stdin is not None:
            self.process.stdin.close()
        self.process.wait(timeout=30)

    def __enter__(self) -> HostileRunner:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


if __name__ == "__main__" and sys.argv[1:2] == ["--serve"]:
    serve()
