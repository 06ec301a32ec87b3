"""Shared pytest set-up for the activeloc tests."""

import torch

# The tests use tiny grids, where intra-op threads only add synchronization; on a loaded 2-core
# machine a 10 x 10 conv2d took ~20 ms with two threads and ~0.3 ms with one.
torch.set_num_threads(1)
