"""Reusing the belief's output buffer on the CPU, without ever handing out memory in use.

Every env step returns a new belief tensor (rollouts keep each step's belief, so the update is
never in place). On the CPU a fresh tensor of that size (164 MB at B = 256, m = 4, G = 200) is a
fresh ``mmap``: the kernel zero-fills and faults in every page on first write, ~50 ms a step on
one core of the project's 2-core machine, half as much as the eager filter update itself. A
collector drops the belief of two steps back, so the same few buffers could serve every step.

:class:`BufferPool` keeps the buffers it handed out and gives one back only when nothing else
holds its memory: the storage's reference count (every tensor and view sharing it counts once,
and so does a NumPy array made from it) shows that only the pool does. Callers always get a view,
never the pool's own tensor object, so that their references are counted too. Memory reached
only through a raw pointer (``data_ptr()``) is not seen; no code in this project does that.
"""

from __future__ import annotations

import torch

__all__ = ["BufferPool"]


def _storage_refs(t: torch.Tensor) -> int | None:
    """References to ``t``'s storage, not counting the temporary storage object made here."""
    count = getattr(torch._C, "_storage_Use_Count", None)
    if count is None:  # a torch without the query: never reuse
        return None
    return count(t.untyped_storage()._cdata) - 1


class BufferPool:
    """Up to ``size`` reusable CPU tensors of one shape and dtype (others: a fresh tensor).

    Only for the CPU: the CUDA caching allocator recycles blocks already, and knows about streams.
    """

    def __init__(self, size: int = 3):
        if size < 1:
            raise ValueError(f"size must be >= 1, got {size}")
        self.size = size
        self._buffers: list[torch.Tensor] = []
        self.reused = 0  # how many requests a pooled buffer served (for tests and benchmarks)

    def get(self, shape, dtype=torch.float32) -> torch.Tensor:
        """A contiguous CPU tensor of ``shape``; its old contents are garbage."""
        shape = torch.Size(shape)
        self._buffers = [b for b in self._buffers if (b.shape, b.dtype) == (shape, dtype)]
        for buf in self._buffers:
            if _storage_refs(buf) == 1:  # the pool's own tensor is the only holder
                self.reused += 1
                return buf.view(shape)
        buf = torch.empty(shape, dtype=dtype)
        if len(self._buffers) < self.size:
            self._buffers.append(buf)
        return buf.view(shape)

    def clear(self) -> None:
        self._buffers.clear()
