"""TD3 on the paper's multimodal vector: the "TD3 multimodal" policy.

    python recipes/td3_multimodal.py                                   # CPU default, 3-4 minutes
    python recipes/td3_multimodal.py env.num_targets=4 env.sensor=range collector.total_frames=90000
    python recipes/td3_multimodal.py --config-name config_multimodal_paper  # 200 x 200 (GPU)
    python recipes/td3_multimodal.py resume=runs/td3_multimodal-.../checkpoints/last.pt
    python -m activeloc.evaluate --policy checkpoint --num-targets 2 --grid-size 64 \\
        --checkpoint runs/td3_multimodal-.../checkpoints/last.pt

The actor sees ``observation``: robot position, this step's measurements and the current
estimates (2 + 4m numbers for bearings as (cos, sin) pairs: the paper's vector), and by default
each target's belief statistics (mean, standard deviations, correlation, entropy) and the
remaining time (2 + 10m + 1 numbers). The TD3 loop is the image recipe's,
``td3_image.py`` beside this file (Python puts a script's own folder first on ``sys.path``).
"""

from __future__ import annotations

import hydra
from td3_image import train as train_td3

from activeloc import training as T

RECIPE, OBS = "td3_multimodal", "multimodal"


def train(cfg) -> dict:
    return train_td3(cfg, recipe=RECIPE, obs=OBS)


@hydra.main(version_base=None, config_path=".", config_name="config_multimodal")
def main(cfg) -> None:
    T.run_or_exit(train, cfg)


if __name__ == "__main__":
    main()
