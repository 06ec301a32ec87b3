"""Two policies' errors on the same episodes, compared episode by episode.

    python benchmarks/paired_gap.py docs/data/learned_paired/distill_brownian_range_m4_s0_ep*.json
    python benchmarks/paired_gap.py --policies checkpoint greedy-local FILE [FILE ...]
    python benchmarks/paired_gap.py ACTOR_FILES ... --reference PLANNER_FILES ...

Every FILE is an evaluation JSON with both policies in it (``python -m activeloc.evaluate
--compare checkpoint,greedy-local ... --json``), so each episode (its targets' start and motion,
the noise draws) is the same for both. The files' episodes are pooled (say ``--seed 0`` to
``4``: 500 episodes) and the first policy's ``final_errors`` minus the second's, per episode,
give the gap: its mean, standard error and a normal 95% interval, next to the ratio of the
means. Pairing removes what the episodes share (how far the targets wander, which dominates
the moving-target cells), so the interval is much narrower than the two means' own standard
errors suggest. Files of the same episodes from other runs (another actor scored alone, the
planner's from the first run) pair up with ``--reference``: the same ``--seed``, episode
count and env settings give the same episodes.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path


def policy_errors(files, policy: str) -> list[float]:
    """``policy``'s per-episode final errors, pooled over ``files`` in their order."""
    out = []
    for path in files:
        rows = [r for r in json.loads(Path(path).read_text()) if r["config"]["policy"] == policy]
        if len(rows) != 1:
            raise ValueError(f"{path}: expected one {policy!r} result, found {len(rows)}")
        if "final_errors" not in rows[0]:
            raise ValueError(f"{path}: no per-episode final_errors (evaluated before 2026-12-17)")
        out.extend(rows[0]["final_errors"])
    return out


def paired_gap(a: list[float], b: list[float]) -> dict:
    """Mean of ``a - b`` per episode, its standard error, a normal 95% interval, the means."""
    if len(a) != len(b) or len(a) < 2:
        raise ValueError(f"need two equal runs of >= 2 episodes, got {len(a)} and {len(b)}")
    n = len(a)
    d = [x - y for x, y in zip(a, b, strict=True)]
    mean = sum(d) / n
    se = math.sqrt(sum((x - mean) ** 2 for x in d) / (n - 1) / n)
    ma, mb = sum(a) / n, sum(b) / n
    return {
        "episodes": n,
        "mean_a": ma,
        "mean_b": mb,
        "ratio": ma / mb,
        "gap": mean,
        "gap_se": se,
        "gap_ci95": (mean - 1.96 * se, mean + 1.96 * se),
        "wins_a": sum(x < 0 for x in d) / n,  # episodes where a's error is the lower
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--policies", nargs=2, default=["checkpoint", "greedy-local"])
    ap.add_argument(
        "--reference",
        nargs="+",
        metavar="FILE",
        help="files holding the second policy, one per FILE and in the same order (other "
        "runs of the same episodes, e.g. the planner's beside another actor); default: FILES",
    )
    args = ap.parse_args(argv)
    a, b = args.policies
    ref = args.reference or args.files
    if len(ref) != len(args.files):
        ap.error(f"--reference needs one file per FILE ({len(args.files)}), got {len(ref)}")
    g = paired_gap(policy_errors(args.files, a), policy_errors(ref, b))
    lo, hi = g["gap_ci95"]
    print(
        f"{g['episodes']} episodes: {a} {g['mean_a']:.3f}, {b} {g['mean_b']:.3f} "
        f"(ratio {g['ratio']:.3f}); {a} - {b} per episode {g['gap']:+.3f} "
        f"(se {g['gap_se']:.3f}, 95% [{lo:+.3f}, {hi:+.3f}]); {a} lower in {g['wins_a']:.0%}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
