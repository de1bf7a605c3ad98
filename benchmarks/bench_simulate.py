"""Time to generate the default simulated recording (106 frames, 5.3 s, seed 0).

Runs the simulation without the cache (and, separately, writing the LVX file and the
sidecar), a few times, and prints the best and median wall time.

    python benchmarks/bench_simulate.py [--repeat 3] [--frames 106]
"""
import argparse
import statistics
import tempfile
import time

from sprintblur.sim import SimConfig, simulate


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--frames", type=int, default=106)
    a = ap.parse_args(argv)
    cfg = SimConfig(n_frames=a.frames)
    gen, cpu, save = [], [], []
    for _ in range(a.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        rec = simulate(cfg, cache=False)
        gen.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            rec.save(d)
            save.append(time.perf_counter() - t0)
    c = rec.runner_counts()
    h = len(c) // 2
    print(f"frames {a.frames}, beams {rec.n_packages * 96}, returns {len(rec.points)}")
    print(f"simulate: best {min(gen):.2f} s, median {statistics.median(gen):.2f} s wall "
          f"(CPU {statistics.median(cpu):.2f} s; the machine may be shared)")
    print(f"save (LVX + sidecar): best {min(save):.2f} s, median {statistics.median(save):.2f} s")
    print(f"runner points per frame: first half {c[:h].mean():.0f}, second half {c[h:].mean():.0f}")


if __name__ == "__main__":
    main()
