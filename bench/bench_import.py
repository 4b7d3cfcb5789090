"""What `import boom_slope` costs: the scripting API's names load their modules on first use, so the
package itself is as cheap as an empty interpreter start. Each figure is the best of REPEATS fresh
interpreters, beside a bare start and beside importing what `boom_slope.simulate` needs, measured
in the same run."""
from __future__ import annotations

import argparse
import subprocess
import sys
import time


def best_start(code: str, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=7)
    args, _ = parser.parse_known_args()  # run_all passes its own arguments to every benchmark
    bare = best_start("pass", args.repeats)
    package = best_start("import boom_slope", args.repeats)
    simulate = best_start("import boom_slope; boom_slope.simulate", args.repeats)
    print(f"interpreter_start_s: {bare:.4f}")
    print(f"import_boom_slope_s: {package:.4f}")
    print(f"import_boom_slope_over_bare_start: {package / bare:.3f}")
    print(f"first_use_of_simulate_s: {simulate:.4f}")
    print(f"import_boom_slope_over_first_use_of_simulate: {package / simulate:.3f}")


if __name__ == "__main__":
    main()
