"""The configuration reference page, docs/config.md, generated from the recipes' YAML files:

    python -m activeloc.config_reference recipes > docs/config.md

Every key of the files in :data:`FILES` with its default and its comment as the YAML writes
them, then what each recipe config changes; tests/test_config.py keeps the page equal to it.
"""

from __future__ import annotations

import sys
from pathlib import Path

# The files of recipes/ that hold defaults, in the order the page lists them.
FILES = (
    ("base.yaml", "Every recipe"),
    ("model/base.yaml", "Networks: both observations (`model.*`)"),
    ("model/multimodal.yaml", "Networks: the multimodal vector (`model=multimodal`)"),
    ("model/image.yaml", "Networks: the belief image (`model=image`)"),
    ("algo/off_policy.yaml", "TD3 and SAC"),
    ("algo/td3.yaml", "TD3 (`td3_multimodal.py`, `td3_image.py`)"),
    ("algo/sac.yaml", "SAC (`sac_multimodal.py`)"),
    ("algo/ppo.yaml", "PPO (`ppo_image.py`)"),
    ("algo/distill.yaml", "Distillation (`distill.py`)"),
    ("paper.yaml", "The paper's TD3 setting (`--config-name config_*_paper`)"),
)
SKIPPED = ("defaults", "hydra")  # Hydra's own blocks


def rows(text: str, prefix: str = "") -> list[tuple[str, str, str]]:
    """(dotted key, default, comment) of every leaf of a recipes YAML file. An indented
    comment line alone continues the comment of the key above it; column-0 comments are the
    file's header."""
    out, stack, leaf = [], [], False  # leaf: the last key line was a leaf of the table
    for line in text.splitlines():
        body, _, comment = line.partition("#")
        if not body.strip():
            if comment.strip() and line[:1] == " " and leaf:
                key, value, text_ = out[-1]
                out[-1] = (key, value, f"{text_} {comment.strip()}")
            continue
        if ":" not in body or body.lstrip().startswith("- "):
            continue
        depth = (len(body) - len(body.lstrip())) // 2
        key, _, value = body.strip().partition(":")
        stack = [*stack[:depth], key]
        leaf = stack[0] not in SKIPPED and bool(value.strip())  # not a block's own line
        if leaf:
            out.append((prefix + ".".join(stack), value.strip(), comment.strip()))
    return out


def markdown(recipes) -> str:
    recipes = Path(recipes)
    out = [
        "# Configuration reference",
        "",
        "Every option of the recipes with its default, as `recipes/` writes it. This page is",
        "generated (`python -m activeloc.config_reference recipes > docs/config.md`) and a test",
        "keeps it equal to the YAML. A recipe's config (`recipes/config_<recipe>.yaml`) composes",
        "`base.yaml`, one `model/` and one `algo/` group and sets only the values that differ;",
        "`python recipes/<recipe>.py --cfg job` prints the composed config, and any key is set on",
        "the command line (`env.num_targets=4`, `model=image` for a group).",
    ]
    for name, title in FILES:
        prefix = "model." if name.startswith("model/") else ""
        out += ["", f"## {title}", "", f"`recipes/{name}`", ""]
        out += ["| key | default | meaning |", "|---|---|---|"]
        for key, value, comment in rows((recipes / name).read_text(), prefix):
            out.append(f"| `{key}` | `{value}` | {comment.replace('|', '/')} |")
    out += ["", "## The recipe configs", "", "What each changes from the files above:", ""]
    for path in sorted(recipes.glob("config_*.yaml")):
        changes = ", ".join(f"`{k}={v}`" for k, v, _ in rows(path.read_text()))
        out.append(f"- `recipes/{path.name}`: {changes or 'nothing'}")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    print(markdown(sys.argv[1] if len(sys.argv) > 1 else "recipes"), end="")
