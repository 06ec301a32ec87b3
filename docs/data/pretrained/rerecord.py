"""Re-score every shipped actor on its recorded episodes and write its record anew.

    python docs/data/pretrained/rerecord.py [NAME ...]

For each cell (sensor, m) of the shipped actors: random and Greedy-Local once, then each actor
of the cell, all with ``python -m activeloc.evaluate`` (100 episodes, seed 0, the torch belief
step, the actor's own env flags), then ``activeloc.pretrained.export`` with the actor's own
training command. The JSONs go to docs/data/pretrained/<cell>.json. Run after a change that
moves the episodes (the estimate's rule for tied maxima).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

from activeloc import pretrained

HERE = Path(__file__).resolve().parent


def evaluate(args: list[str]) -> list[dict]:
    cmd = [sys.executable, "-m", "activeloc.evaluate", *args, "--episodes", "100", "--seed", "0"]
    cmd += ["--threads", "1", "--belief-kernel", "torch", "--json"]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    res = json.loads(out)
    return res if isinstance(res, list) else [res]


def main(names: list[str]) -> int:
    cells: dict[str, list[str]] = {}
    for name in names or pretrained.names():
        cells.setdefault(pretrained.info(name)["evaluate"], []).append(name)
    for flags, members in cells.items():
        planners = evaluate(["--compare", "random,greedy-local", *flags.split()])
        rows = list(planners)
        for name in members:
            rec = pretrained.info(name)
            actor = evaluate(["--policy", "checkpoint", "--checkpoint", f"pretrained:{name}",
                              *flags.split()])  # fmt: skip
            rows += actor
            with tempfile.TemporaryDirectory() as tmp:
                src = Path(tmp) / "src.pt"
                src.write_bytes(pretrained.path(name).read_bytes())
                pretrained.export(src, name, evaluation=planners + actor, train=rec["train"])
            new = pretrained.info(name)
            print(f"{name}: {rec['final_error_mean']} -> {new['final_error_mean']}; planners "
                  f"{rec['planners']} -> {new['planners']}", flush=True)  # fmt: skip
        cell = members[0].split("-", 1)[1].replace("multimodal-", "")
        (HERE / f"{cell}.json").write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
