"""The long run of the mutation suite: N damaged recordings through reader, info, process and
the viewer's loader, with counts per outcome.

Run: ``.venv/bin/python benchmarks/fuzz_recordings.py --variants 20000 --seed 7``.

The variants are those of ``tests/robustness/test_mutations.py`` (same generator, same sources:
two-frame copies of the shipped recordings in five layouts and the small files of
``../shared/data``), only more of them and any seed. Prints, per target, how many variants
returned data (``ok``), raised one of our errors (``error``) or failed (``crash``,
``timeout``, ``memory``, ``bad_message``, ``foreign_warning``), the CPU time per variant, the
largest traced memory peak, the variant kinds drawn, and every failure with the seed and index
that reproduce it (``--only INDEX`` runs that one variant and prints what each target did).
Exit code 1 when anything failed.
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "robustness"))

import _mutate as M  # noqa: E402
import _sources as S  # noqa: E402
import _targets as T  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=5000, help="how many variants (5000)")
    ap.add_argument("--seed", type=int, default=20240501, help="generator seed (the test's)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (2)")
    ap.add_argument(
        "--targets", default=",".join(T.TARGETS), help=f"comma list of {', '.join(T.TARGETS)}"
    )
    ap.add_argument("--time-limit", type=float, default=20.0, help="s per target and variant")
    ap.add_argument("--memory-cap-mb", type=float, default=256.0, help="traced peak cap, MiB")
    ap.add_argument(
        "--trace-every",
        type=int,
        default=1,
        metavar="K",
        help="tracemalloc on every K-th variant (1: all; it doubles a run's time)",
    )
    ap.add_argument("--no-trace", action="store_true", help="no tracemalloc at all")
    ap.add_argument("--only", type=int, metavar="INDEX", help="run one variant and print it")
    ap.add_argument(
        "--shared",
        type=Path,
        default=Path(os.environ.get("STEREOVIZ_SHARED_DATA", REPO.parent / "shared" / "data")),
        help="the shared test data folder (its third_party/ files are sources too)",
    )
    ap.add_argument("--keep", type=Path, help="write every failing variant into this folder")
    args = ap.parse_args()
    targets = tuple(t.strip() for t in args.targets.split(",") if t.strip())
    for t in targets:
        if t not in T.TARGETS:
            ap.error(f"--targets: expected some of {', '.join(T.TARGETS)}, got {t!r}")

    work = Path(tempfile.mkdtemp(prefix="stereoviz-fuzz-"))
    third_party = args.shared / "third_party"
    files = S.shipped_files(REPO / "recordings", work, ("default", "smoke_glass"))
    files += S.shared_files(third_party if third_party.is_dir() else None)
    if not files:
        print("no sources: neither recordings/ nor the shared data are present", file=sys.stderr)
        return 2
    options = {
        "time_limit_s": args.time_limit,
        "memory_cap_bytes": int(args.memory_cap_mb * 2**20),
        "trace_memory": not args.no_trace,
    }
    print(f"{len(files)} sources, {args.variants} variants, seed {args.seed}, {args.jobs} jobs")
    start = time.perf_counter()
    if args.only is not None:
        names = [str(f) for f in files]
        results = T.run_share(names, args.variants, args.seed, 0, 1, options, targets, args.only)
        for r in results:
            o = r.outcome
            print(f"#{r.index} {r.label}\n  {o.target}: {o.status} ({o.seconds:.3f} s) {o.detail}")
        return 1 if any(r.outcome.failed for r in results) else 0
    results = T.run_parallel(files, args.variants, args.seed, jobs=args.jobs, targets=targets,
                             trace_every=args.trace_every, **options)  # fmt: skip
    wall = time.perf_counter() - start

    counts: dict[str, collections.Counter[str]] = {t: collections.Counter() for t in targets}
    cpu: collections.Counter[str] = collections.Counter()
    peak: dict[str, int] = dict.fromkeys(targets, 0)
    for r in results:
        o = r.outcome
        counts[o.target][o.status] += 1
        cpu[o.target] += o.cpu_s
        peak[o.target] = max(peak[o.target], o.peak_bytes)
    n = len({r.index for r in results})
    total = sum(cpu.values())
    print(f"\n{n} variants in {wall:.1f} s wall, {total:.1f} s CPU in the targets "
          f"({total / n * 1e3:.1f} ms per variant)")  # fmt: skip
    statuses = ["ok", "error", *T.FAILURES]
    print(f"{'target':<9}" + "".join(f"{s:>16}" for s in statuses) + "  ms CPU/var  peak MiB")
    for t in targets:
        row = "".join(f"{counts[t][s]:>16}" for s in statuses)
        print(f"{t:<9}{row}{cpu[t] / n * 1e3:>12.1f}{peak[t] / 2**20:>10.1f}")
    kinds = collections.Counter(r.kind for r in results if r.outcome.target == targets[0])
    print("kinds: " + ", ".join(f"{k} {c}" for k, c in sorted(kinds.items())))
    failed = [r for r in results if r.outcome.failed]
    if failed and args.keep:
        args.keep.mkdir(parents=True, exist_ok=True)
        wanted = {r.index for r in failed}
        for i, v in enumerate(M.iter_variants(S.load_sources(files), args.variants, args.seed)):
            if i in wanted:
                (args.keep / f"variant-{args.seed}-{i}.mcap").write_bytes(v.data)
    for r in failed:
        o = r.outcome
        print(f"FAIL #{r.index} {r.label} -> {o.target}: {o.status}: {o.detail}")
    print(f"{len(failed)} failures (reproduce one: --seed {args.seed} --only INDEX)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
