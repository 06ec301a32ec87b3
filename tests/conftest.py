"""Shared pytest set-up for the activeloc tests."""

import os
import shutil

import pytest
import torch

# The tests use tiny grids, where intra-op threads only add synchronization; on a loaded 2-core
# machine a 10 x 10 conv2d took ~20 ms with two threads and ~0.3 ms with one.
torch.set_num_threads(1)


def pytest_collection_modifyitems(items):
    # Paper-sized tests are slow too: -m "not slow" is the everyday tier without either.
    for item in items:
        if item.get_closest_marker("integration") is not None:
            item.add_marker(pytest.mark.slow)


@pytest.fixture
def tiny_env():
    """A factory of small envs: 16 x 16 grids, 2 targets, 4 envs, 10 steps, seed 0.

    ``tiny_env(**overrides)`` takes any :class:`~activeloc.env.ActiveLocalizationEnv` keyword.
    """
    from activeloc import ActiveLocalizationEnv

    def make(**overrides):
        kw = dict(num_targets=2, grid_size=16, batch_size=(4,), max_steps=10, seed=0)
        return ActiveLocalizationEnv(**{**kw, **overrides})

    return make


@pytest.fixture
def cpp_kernel():
    """The C++ belief kernel, built (or loaded from torch's extension cache) for the test.

    Skips only where no C++ compiler is installed; a build that fails with one is a failure.
    """
    if shutil.which(os.environ.get("CXX", "c++")) is None:
        pytest.skip("no C++ compiler to build the C++ belief kernel with")
    from activeloc import belief_cpu

    belief_cpu.load()
