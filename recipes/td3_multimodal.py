"""TD3 on the paper's multimodal vector: the "TD3 multimodal" policy.

    python recipes/td3_multimodal.py                                   # CPU default, ~15 minutes
    python recipes/td3_multimodal.py env.num_targets=4 env.sensor=range collector.total_frames=90000
    python recipes/td3_multimodal.py --config-name config_multimodal_paper  # 200 x 200 (GPU)
    python recipes/td3_multimodal.py resume=runs/td3_multimodal-.../checkpoints/last.pt
    python -m activeloc.evaluate --policy td3 --num-targets 2 --grid-size 64 \\
        --checkpoint runs/td3_multimodal-.../checkpoints/last.pt

The actor sees ``observation``: robot position, this step's measurements and the current
estimates (2 + 4m numbers for bearings as (cos, sin) pairs). The loop is the image recipe's
(TorchRL's TD3, in ``td3_image.py``): collect a batch with a noisy actor, store its transitions, run
``utd_ratio * frames`` critic updates with an actor and target update every
``policy_update_delay`` of them, evaluate and checkpoint every N frames.
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra

# recipes/ is a folder of scripts, not a package: make the image recipe importable from here,
# however this file is run, so both observations share one TD3 loop.
sys.path.insert(0, str(Path(__file__).resolve().parent))
import td3_image  # noqa: E402

from activeloc import training as T  # noqa: E402

RECIPE, OBS = "td3_multimodal", "multimodal"


def train(cfg) -> dict:
    return td3_image.train(cfg, recipe=RECIPE, obs=OBS)


@hydra.main(version_base=None, config_path=".", config_name="config_multimodal")
def main(cfg) -> None:
    T.run_or_exit(train, cfg)


if __name__ == "__main__":
    main()
