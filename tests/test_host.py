"""The host record and the kernel pins of the ``mvbench`` command (docs/evaluation.md, "What reproduces bit for bit")."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

from mvbench import host

X86 = platform.machine().lower() in ("x86_64", "amd64")


def test_pins_fill_in_what_the_user_did_not_set():
    env = {"ONEDNN_MAX_CPU_ISA": "AVX512_CORE"}  # the user's own choice is kept
    pinned = host.pin_dispatch(env)
    if X86:
        assert pinned == {**host.PORTABLE_DISPATCH, "ONEDNN_MAX_CPU_ISA": "AVX512_CORE"} == env
    assert host.pin_dispatch({host.NATIVE: "1"}) == {}  # opted out: the libraries choose


def test_the_command_pins_and_a_call_with_arguments_does_not(monkeypatch, capsys):
    from mvbench.cli import main

    for key in host.PORTABLE_DISPATCH:  # absent now, restored to absent afterwards
        monkeypatch.setenv(key, "x")
        monkeypatch.delenv(key)
    assert main(["ls", "quality"]) == 0  # a library call (tests, scripts): the process is not mvbench's
    assert not any(k in os.environ for k in host.PORTABLE_DISPATCH)
    monkeypatch.setattr(sys, "argv", ["mvbench", "ls", "quality"])
    assert main() == 0  # the mvbench command itself
    assert {k: os.environ.get(k) for k in host.PORTABLE_DISPATCH} == (host.PORTABLE_DISPATCH if X86 else dict.fromkeys(host.PORTABLE_DISPATCH))
    capsys.readouterr()


def test_host_info_names_what_makes_numbers_host_dependent():
    info = host.host_info()
    assert {"cpu_model", "cpu_capability", "blas", "numpy_blas", "torch_threads", "cores", "dispatch_pins"} <= set(info)
    assert info["cpu_model"] and info["cpu_capability"] and info["numpy_blas"] != "unknown"
    assert host.dispatch_key().split("|")[0] == info["cpu_capability"]
    json.dumps(info)  # it goes into every cell file


@pytest.mark.integration  # a process of its own: the pins must be in place before torch runs a kernel
@pytest.mark.skipif(not X86, reason="the pins are x86 instruction levels")
def test_a_process_of_the_mvbench_command_runs_at_avx2(tmp_path):
    out = tmp_path / "bench.json"
    env = {k: v for k, v in os.environ.items() if k not in (*host.PORTABLE_DISPATCH, host.NATIVE)}
    subprocess.run([sys.executable, "-m", "mvbench.cli", "bench-encoders", "--encoders", "random-cnn", "--batch", "4",
                    "--repeats", "1", "--json", str(out)], env=env, check=True, capture_output=True)  # fmt: skip
    (row,) = json.loads(out.read_text())
    assert row["host"]["dispatch_pins"] == host.PORTABLE_DISPATCH
    assert row["host"]["cpu_capability"] in ("AVX2", "DEFAULT")  # AVX2, or less on a CPU without it


def test_release_memory_hands_freed_heap_pages_back():
    """A long-lived worker's resident size only grew (an admission worker reached 9.2 GB) until evaluate() began
    to trim the C heap after each config: freed small allocations stay resident until then."""
    import platform

    import numpy as np

    from mvbench.host import release_memory

    if platform.system() != "Linux":
        assert release_memory() is False
        return

    def rss_mb() -> float:
        return int(open("/proc/self/status").read().split("VmRSS:")[1].split()[0]) / 1024

    chunks = [np.ones(4096) for _ in range(40_000)]  # 1.25 GB in 32 KB arrays, below glibc's mmap threshold
    del chunks[:-1]  # free all but the last, which pins the top of the heap (so glibc does not trim by itself)
    freed = rss_mb()
    assert release_memory() is True
    assert rss_mb() < freed - 1000, (freed, rss_mb())  # measured: 1,290 MB resident before, 40 MB after
