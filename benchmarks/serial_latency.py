"""Round trip and deadline misses of the serial plant through a pseudo-terminal.

Run from the repository root::

    python benchmarks/serial_latency.py                 # 60 s per protocol at 33 Hz (~2 min)
    python benchmarks/serial_latency.py --seconds 5     # a quick look

The device emulator runs in a separate process (a few lines of its own, see _start_device), as
a rig would be a separate machine; ``--in-process`` runs it in a thread instead. Per protocol
the host runs ``--seconds`` of control steps at ``--Ts`` (0.03 s = 33 Hz) with a
sinusoidal input and ``--compute-ms`` of simulated controller work per step, and reports:

* round trip, ms: mbi-line: the device's time from sending a state frame to receiving the
  command, minus the host's own time between receiving the frame and sending the command
  (the link both ways plus the I/O on both ends); edro-legacy: poll byte out to the 14-byte
  reply in, as the host measures it.
* state age, ms: from the state's arrival to ``step`` returning it.
* late, ms (edro-legacy): how far after its scheduled time each poll went out.
* deadline misses: steps whose command did not act over exactly the next period (mbi-line)
  or whose poll was more than 10 % of Ts late (edro-legacy), and lost/corrupt samples.

A raw pty echo (a 20-byte message to a bare echo process, every Ts) gives the floor.

The two protocols take turns (``benchmarks/_alternate.py``): after an untimed second of each,
each protocol's ``--seconds`` are cut into ``--repeats`` segments (a fresh device and
connection each), run mbi-line, edro-legacy, edro-legacy, mbi-line, ..., so a change of load
on a shared machine hits both alike. The figures pool every segment's steps; "rtt med
[min-max]" is the range of the segments' own medians. The usable CPUs and the load average
are printed at start and end.
"""

from __future__ import annotations

import argparse
import os
import select
import subprocess
import sys
import time
import tty
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import _alternate as alt  # noqa: E402

from mbi_cli.hardware import Emulator, Layout, SerialPlant  # noqa: E402
from mbi_cli.plants import Pendulum  # noqa: E402
from tests.standin import JointStandIn  # noqa: E402


def _pct(x: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(x), q)) if x else float("nan")


def _ms(v: float) -> str:
    """A column of 8: the number, or '-' where the protocol has no such figure."""
    return f"{'-':>8}" if np.isnan(v) else f"{v:>8.3f}"


def raw_pty_echo(n: int, Ts: float) -> list[float]:  # noqa: N803
    """Round trips, s, of a 20-byte message through a pty to an echo process, every Ts."""
    master, slave = os.openpty()
    tty.setraw(slave)
    pid = os.fork()
    if pid == 0:  # the echo process: as bare as a device can be in Python
        os.close(slave)
        while True:
            select.select([master], [], [])
            data = os.read(master, 4096)
            if data == b"q":
                os._exit(0)
            os.write(master, data)
    os.close(master)
    msg, out = b"$U,12345,1500*ABCD\n", []
    try:
        t_next = time.perf_counter()
        for _ in range(n):
            t_next += Ts
            time.sleep(max(t_next - time.perf_counter(), 0.0))
            t0 = time.perf_counter()
            os.write(slave, msg)
            got = b""
            while len(got) < len(msg):
                got += os.read(slave, 64)
            out.append(time.perf_counter() - t0)
    finally:
        os.write(slave, b"q")
        os.waitpid(pid, 0)
        os.close(slave)
    return out


def _start_device(protocol: str, Ts: float, in_process: bool):  # noqa: N803
    plant = Pendulum(Ts=Ts) if protocol == "mbi-line" else JointStandIn(Ts=Ts)
    if in_process:
        emu = Emulator(plant, protocol=protocol).start()
        return plant, emu.path, emu.stop
    # the same device in a process of its own (as a rig is): prints its pty, serves until SIGTERM
    code = (
        "import sys; sys.path.insert(0, sys.argv[3])\n"
        "from mbi_cli.hardware.emulator import Emulator, serve\n"
        "from mbi_cli.plants import Pendulum\n"
        "from tests.standin import JointStandIn\n"
        "Ts = float(sys.argv[2])\n"
        "plant = Pendulum(Ts=Ts) if sys.argv[1] == 'mbi-line' else JointStandIn(Ts=Ts)\n"
        "ready = lambda e: print(e.path, flush=True)\n"
        "serve(Emulator(plant, protocol=sys.argv[1]), on_ready=ready)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, protocol, str(Ts), str(ROOT)],
        cwd=ROOT, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    path = proc.stdout.readline().strip()

    def stop() -> None:
        proc.terminate()  # SIGTERM: the emulator stops cleanly
        try:
            proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()

    return plant, path, stop


def run(protocol: str, seconds: float, Ts: float, compute_s: float, in_process: bool) -> dict:  # noqa: N803
    """One segment of a protocol: its raw figures (lists of seconds, counts)."""
    sim, path, stop = _start_device(protocol, Ts, in_process)
    layout = Layout.from_plant(sim)
    seg = {"steps": int(round(seconds / Ts)), "rtt": [], "age": [], "late": [], "misses": 0,
           "lost": 0, "corrupt": 0}  # fmt: skip
    try:
        with SerialPlant(path, layout, protocol=protocol) as plant:
            plant.reset()
            amp = 0.5 * np.asarray(layout.u_high)
            for k in range(seg["steps"]):
                if compute_s:
                    t_end = time.perf_counter() + compute_s
                    while time.perf_counter() < t_end:
                        pass
                _, info = plant.step(amp * np.sin(2 * np.pi * 0.5 * k * Ts))
                if info["rtt_s"] is not None:
                    seg["rtt"].append(info["rtt_s"])
                seg["age"].append(info["state_age_s"])
                if "late_s" in info:
                    seg["late"].append(info["late_s"])
                seg["misses"] += bool(info["deadline_miss"])
                seg["lost"] += info["lost"]
                seg["corrupt"] += info["corrupt"]
    finally:
        stop()
    return seg


def summary(protocol: str, segments: list[dict]) -> dict:
    """A protocol's figures over all its segments."""
    rtt, age, late = ([x for g in segments for x in g[k]] for k in ("rtt", "age", "late"))
    steps, misses = (sum(g[k] for g in segments) for k in ("steps", "misses"))
    return {
        "protocol": protocol,
        "steps": steps,
        "rtt_med_ms": 1e3 * _pct(rtt, 50),
        "rtt_seg_ms": alt.spread(1e3 * _pct(g["rtt"], 50) for g in segments),
        "rtt_p99_ms": 1e3 * _pct(rtt, 99),
        "rtt_max_ms": 1e3 * max(rtt) if rtt else float("nan"),
        "age_med_ms": 1e3 * _pct(age, 50),
        "age_p99_ms": 1e3 * _pct(age, 99),
        "late_med_ms": 1e3 * _pct(late, 50) if late else float("nan"),
        "late_p99_ms": 1e3 * _pct(late, 99) if late else float("nan"),
        "late_max_ms": 1e3 * max(late) if late else float("nan"),
        "misses": misses,
        "miss_frac": misses / max(steps, 1),
        "lost": sum(g["lost"] for g in segments),
        "corrupt": sum(g["corrupt"] for g in segments),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="run length per protocol")
    ap.add_argument("--Ts", type=float, default=0.03, help="sampling period, s (33 Hz)")
    ap.add_argument("--compute-ms", type=float, default=0.0, help="controller work per step")
    ap.add_argument("--protocol", choices=["both", "mbi-line", "edro-legacy"], default="both")
    ap.add_argument("--in-process", action="store_true", help="emulator in a thread")
    ap.add_argument("--repeats", type=int, default=4, help="alternating segments (default 4)")
    a = ap.parse_args()
    print(alt.machine("start"))
    echo = raw_pty_echo(int(min(a.seconds, 10.0) / a.Ts), a.Ts)
    print(f"raw pty echo, 20 bytes to a bare echo process every Ts: median "
          f"{1e3 * _pct(echo, 50):.3f} ms, p99 {1e3 * _pct(echo, 99):.3f} ms "
          f"({len(echo)} round trips)")  # fmt: skip
    protocols = ["mbi-line", "edro-legacy"] if a.protocol == "both" else [a.protocol]
    res = alt.alternate(
        {p: lambda p=p: run(p, a.seconds / a.repeats, a.Ts, a.compute_ms * 1e-3, a.in_process)
         for p in protocols},
        a.repeats,
        warm={p: lambda p=p: run(p, 1.0, a.Ts, a.compute_ms * 1e-3, a.in_process)
              for p in protocols},
    )  # fmt: skip
    print(alt.machine("end"))
    rows = [summary(p, [smp.value for smp in samples]) for p, samples in res.items()]
    where = "thread" if a.in_process else "separate process"
    print(
        f"\nSerialPlant <-> Emulator ({where}) over a pty, Ts = {a.Ts * 1e3:.1f} ms "
        f"({1 / a.Ts:.1f} Hz), {a.seconds:.0f} s each in {a.repeats} alternating segments, "
        f"compute {a.compute_ms:.1f} ms/step"
    )
    cols = ["steps", "rtt med", "rtt p99", "rtt max", "age med", "age p99", "late med",
            "late p99", "late max", "misses", "miss %"]  # fmt: skip
    head = (f"{'protocol':<12} " + " ".join(f"{c:>8}" for c in cols) + f" {'lost':>5} "
            f"{'corr':>5} {'rtt med [min-max] of segments':>30}")  # fmt: skip
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['protocol']:<12} {r['steps']:>8d} {r['rtt_med_ms']:>8.3f} {r['rtt_p99_ms']:>8.3f} "
            f"{r['rtt_max_ms']:>8.3f} {r['age_med_ms']:>8.3f} {r['age_p99_ms']:>8.3f} "
            f"{_ms(r['late_med_ms'])} {_ms(r['late_p99_ms'])} {_ms(r['late_max_ms'])} "
            f"{r['misses']:>8d} {100 * r['miss_frac']:>7.2f}% {r['lost']:>5d} {r['corrupt']:>5d} "
            f"{format(r['rtt_seg_ms'], '.3f'):>30}"
        )
    print("(times in ms; rtt: link round trip; age: state arrival to step() return; late: "
          "how far after its scheduled time a poll went out, edro-legacy only: mbi-line is "
          "clocked by the device)")  # fmt: skip


if __name__ == "__main__":
    main()
