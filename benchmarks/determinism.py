"""Is a training run bit-reproducible across processes on this device, and what do XLA's deterministic ops cost?

    python benchmarks/determinism.py --task ant_target --preset paper --total-steps 10000000    # one GPU
    python benchmarks/determinism.py --task point_mass --preset tiny --total-steps 4800 --eval-every 1 \\
        --variants default                                                                     # a CPU, seconds

For each variant (`--variants`; the XLA flags it adds to `XLA_FLAGS`):

``default``
    no flag: what every run of the project uses;
``deterministic``
    ``--xla_gpu_deterministic_ops=true`` (XLA's GPU kernels without atomics whose order can vary: scatter-adds and
    reductions in a fixed order);
``deterministic_noautotune``
    the same and ``--xla_gpu_autotune_level=0`` (no timing-based choice of GEMM / convolution algorithms, which can
    differ from one process to the next),

the same command, ``python -m sgd_jax.train --task T --method M --preset P --total-steps N --eval-every E --seed S``,
runs `--repeats` times, each in a fresh process with its own run directory. The runs of a variant are compared
line by line in their metrics.jsonl, every key but the clocks (`wall_time`, `units_per_s`), floats compared exactly
(their JSON text): `identical` says whether every run of the variant wrote the same metrics, and `differences` lists
the first differing keys of each run against the first (chunk, key, both values). A variant's rate is its runs'
median steady env-steps/s, from the metrics' own `wall_time`: the env steps after the first chunk (which holds the
compilation) over the seconds after it, the chunks that end with an evaluation (`--eval-every`) left out. Each
training process runs alone, without the compilation cache and without preallocating the device's memory (this
process touches the device only after the runs, to name it). On a CPU only the ``default`` variant means anything
(the flags are GPU flags, ignored there).

A run that fails (its exit code, `--run-timeout`, fewer than 2 metrics lines) stops the benchmark with exit 1:
the JSON is still written, with `complete: false`, the `error` and every variant finished before it, and the run
directories are kept (the temporary folder too) to read.

Writes a JSON (`--out`, default `benchmarks/results/determinism_<device>_<task>.json`): the card and versions, the
command, and per variant its flags, each run's steady rate and wall seconds, `identical`, `differences`, and its
rate against ``default``'s.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")  # this process only writes the JSON

from _common import describe_device, device_tag, write_json  # noqa: E402

from sgd_jax.loop import read_metrics  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
VARIANTS: dict[str, tuple[str, ...]] = {
    "default": (),
    "deterministic": ("--xla_gpu_deterministic_ops=true",),
    "deterministic_noautotune": ("--xla_gpu_deterministic_ops=true", "--xla_gpu_autotune_level=0"),
}
CLOCK_KEYS = frozenset({"wall_time", "units_per_s"})


def _flatten(line: dict[str, Any], prefix: str = "") -> dict[str, str]:
    """`{key path: JSON text of the value}` of one metrics line, the clocks left out."""
    out: dict[str, str] = {}
    for key, value in line.items():
        if not prefix and key in CLOCK_KEYS:
            continue
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, f"{path}."))
        else:
            out[path] = json.dumps(value)
    return out


def compare_metrics(first: list[dict], other: list[dict], limit: int = 5) -> list[dict[str, Any]]:
    """The first `limit` differences of `other`'s metrics lines against `first`'s: a missing or extra line, or a key
    whose value's JSON text differs (chunk, key, both values)."""
    diffs: list[dict[str, Any]] = []
    if len(first) != len(other):
        diffs.append({"chunk": None, "key": "lines", "first": len(first), "other": len(other)})
    for a, b in zip(first, other, strict=False):
        fa, fb = _flatten(a), _flatten(b)
        for key in sorted(set(fa) | set(fb)):
            if fa.get(key) != fb.get(key):
                diffs.append({"chunk": a.get("chunk"), "key": key, "first": fa.get(key), "other": fb.get(key)})
                if len(diffs) >= limit:
                    return diffs
    return diffs


def steady_rate(lines: list[dict]) -> float | None:
    """Env steps per second after the first chunk (the compilation's), from the lines' own `units` and `wall_time`,
    leaving out the chunks that ended with an evaluation (its episodes, and the first one's compilation)."""
    units = seconds = 0.0
    for prev, line in zip(lines, lines[1:], strict=False):
        if any(key.startswith("eval/") for key in line):
            continue
        units += line["units"] - prev["units"]
        seconds += line["wall_time"] - prev["wall_time"]
    return units / seconds if seconds > 0 else None


def train_command(args: argparse.Namespace, run_dir: Path) -> list[str]:
    cmd = [sys.executable, "-m", "sgd_jax.train", "--task", args.task, "--method", args.method]
    cmd += ["--preset", args.preset, "--total-steps", str(args.total_steps), "--seed", str(args.seed)]
    cmd += ["--eval-every", str(args.eval_every), "--checkpoint-every", "1000000", "--quiet", "--run-dir", str(run_dir)]
    if args.num_envs:
        cmd += ["--a2c.num-envs", str(args.num_envs)]
    return cmd


class RunFailed(RuntimeError):
    """One training process failed (its exit code, or no metrics to compare)."""


def child_env(flags: tuple[str, ...]) -> dict[str, str]:
    """The training process's environment: the variant's XLA flags added, no compilation cache (a second process
    must compile and autotune for itself), no memory preallocation (a variant's processes run one at a time)."""
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env["XLA_FLAGS"] = " ".join(filter(None, (env.get("XLA_FLAGS", ""), *flags)))
    env["JAX_ENABLE_COMPILATION_CACHE"] = "false"
    return env


def run_variant(args: argparse.Namespace, name: str, flags: tuple[str, ...], work: Path) -> dict[str, Any]:
    runs: list[dict[str, Any]] = []
    metrics: list[list[dict]] = []
    for rep in range(args.repeats):
        run_dir = work / name / f"run{rep}"
        shutil.rmtree(run_dir, ignore_errors=True)  # a reused --work-dir: this run starts afresh
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(
                train_command(args, run_dir), cwd=REPO, env=child_env(flags), capture_output=True, text=True,
                timeout=args.run_timeout or None,
            )  # fmt: skip
        except subprocess.TimeoutExpired:
            raise RunFailed(
                f"variant {name} run {rep} ran past --run-timeout {args.run_timeout} s ({run_dir})"
            ) from None
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            sys.stderr.write(proc.stderr[-4000:])
            raise RunFailed(f"variant {name} run {rep} failed with exit {proc.returncode} ({run_dir})")
        lines = read_metrics(run_dir)
        if len(lines) < 2:
            raise RunFailed(f"variant {name} run {rep} wrote {len(lines)} metrics lines in {run_dir}: need >= 2 chunks")
        metrics.append(lines)
        rate = steady_rate(lines)
        runs.append({"wall_s": wall, "chunks": len(lines), "steady_env_steps_per_s": rate})
        print(
            f"[determinism] {name} run {rep}: {wall:.1f} s, steady {rate or float('nan'):,.0f} env-steps/s",
            file=sys.stderr,
        )
    diffs = [compare_metrics(metrics[0], other) for other in metrics[1:]]
    rates = [r["steady_env_steps_per_s"] for r in runs if r["steady_env_steps_per_s"]]
    return {
        "xla_flags": list(flags),
        "runs": runs,
        "steady_env_steps_per_s": statistics.median(rates) if rates else None,
        "identical": all(not d for d in diffs),
        "differences": diffs,
        "final_line": {
            k: metrics[0][-1].get(k)
            for k in ("units", "dense_return", "eval/success_rate", "loss/total")
            if k in metrics[0][-1]
        },
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--task", default="ant_target")
    p.add_argument("--method", default="dense", help="a method that needs no model (dense, sparse)")
    p.add_argument("--preset", default="paper")
    p.add_argument("--num-envs", type=int, default=0, help="override the preset's envs (0: the preset's)")
    p.add_argument("--total-steps", type=int, default=10_000_000)
    p.add_argument("--eval-every", type=int, default=5, help="evaluate every this many chunks (0: never)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--repeats", type=int, default=2, help="processes per variant (>= 2 to compare)")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--work-dir", default=None, help="where the runs go (default: a temporary folder, removed)")
    p.add_argument("--run-timeout", type=float, default=0.0, help="seconds one training process may take (0: none)")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    if args.repeats < 2:
        p.error(f"--repeats must be >= 2 to compare runs, got {args.repeats}")
    if args.total_steps <= 0:
        p.error(f"--total-steps must be positive, got {args.total_steps}")
    work = Path(args.work_dir).resolve() if args.work_dir else Path(tempfile.mkdtemp(prefix="determinism_"))
    result: dict[str, Any] = {
        "benchmark": "determinism",
        "command": train_command(args, Path("RUN"))[1:],
        "settings": vars(args),
        "variants": {},
        "complete": False,
    }
    failed = None
    try:
        for name in args.variants:
            result["variants"][name] = run_variant(args, name, VARIANTS[name], work)
        result["complete"] = True
    except RunFailed as exc:
        failed = str(exc)
        result["error"] = failed
    finally:
        if not args.work_dir and failed is None:
            shutil.rmtree(work, ignore_errors=True)
    # the parent touches the device only now, so that it holds none of its memory while the runs train
    result["device"] = describe_device()
    out = (
        Path(args.out)
        if args.out
        else Path(__file__).parent / "results" / f"determinism_{device_tag()}_{args.task}.json"
    )
    base = result["variants"].get("default", {}).get("steady_env_steps_per_s")
    for v in result["variants"].values():
        rate = v["steady_env_steps_per_s"]
        v["rate_vs_default"] = rate / base if base and rate else None
    for name, v in result["variants"].items():
        print(
            f"{name:>26}: identical {v['identical']}, steady {v['steady_env_steps_per_s'] or 0:,.0f} env-steps/s"
            f" ({v['rate_vs_default'] or float('nan'):.3f}x default)",
            file=sys.stderr,
        )
    write_json(result, out)
    if failed is not None:
        print(
            f"determinism: {failed}; the runs so far are in {out}, the run directories kept in {work}", file=sys.stderr
        )
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
