"""The belief's CPU kernels: the C++ torch ops ``torch.ops.activeloc.measure`` (the measurement
step, with detections and misses in worlds with limited sensing), ``predict`` (the Bayes
prediction), ``detection`` (every cell's detection probability) and ``segment_blocked`` (the
line-of-sight test of many points, the planners' hot spot in a forest).

The source is ``activeloc/csrc/belief_step.cpp``. :func:`load` builds it on first use with
:func:`torch.utils.cpp_extension.load` (the system's C++ compiler and ``ninja``; about half a
minute, once per machine) into torch's extension cache (``$TORCH_EXTENSIONS_DIR``, else
``~/.cache/torch_extensions``), under torch's file lock, so parallel workers build it once;
later processes only load it. The op checks the dtype, shape, contiguity and device of every
tensor it gets and runs its envs over ``torch.get_num_threads()`` threads
(``at::parallel_for``).

What one call does, per env: the field (polynomial atan2 or hypot) row by row, the update of
every target into a per-thread scratch copy with the row maxima, then the max-normalized
belief streamed to ``out`` (non-temporal stores on x86), the argmax cell and the image mean:
one read of the belief and one write of the output. See the source's header.

The detection plane decides most cells from intervals per row (the range, the field of view and
each disc's shadow are each one or two intervals of a row, computed in double precision) and
evaluates :func:`activeloc.world.visible`'s float32 formula only near their edges, so it agrees
with :func:`activeloc.world.detection_plane` except at cells within float rounding of an edge.
"""

from __future__ import annotations

import hashlib
import logging
import platform
import warnings
from pathlib import Path

import torch

from activeloc.sensors import _ATAN_COEFFS

__all__ = ["load", "available", "measure", "predict", "detection", "segment_blocked", "BuildError"]

SOURCE = Path(__file__).with_name("csrc") / "belief_step.cpp"
# -fno-trapping-math lets the selects of the atan2 and the clamps vectorize; no code here reads
# the floating-point exception flags.
# -fopenmp: torch's at::parallel_for is OpenMP code inlined into the op (without it, one thread).
_FLAGS = ["-O3", "-march=native", "-fno-math-errno", "-fno-trapping-math", "-fopenmp"]


class BuildError(RuntimeError):
    """The C++ kernel could not be built or loaded on this machine."""


def _cpu_key() -> str:
    """A short hash of what ``-march=native`` compiles for, so a shared cache never hands one
    CPU's build to another."""
    text = platform.machine() + platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            lines = [line for line in f if line.startswith(("flags", "model name"))]
        text += "".join(lines[:2])
    except OSError:
        pass
    return hashlib.sha256(text.encode()).hexdigest()[:10]


_OUTCOME: list = []  # [None] once built and loaded, [BuildError] once a build failed


def load() -> None:
    """Build (or load from the cache) the op and register ``torch.ops.activeloc.measure``.

    Raises :class:`BuildError` with the end of the compiler's message when that fails; the
    outcome is kept for the process, so a failed build is tried once.
    """
    if _OUTCOME:
        if _OUTCOME[0] is not None:
            raise _OUTCOME[0]
        return
    cpp_extension = _cpp_extension()
    defines = [f"-DATAN_C{i}={c!r}f" for i, c in enumerate(_ATAN_COEFFS)]
    # torch rebuilds when the source or the flags change; the header's hash is a flag, so an
    # edit of the header alone rebuilds too.
    header = hashlib.sha256(SOURCE.with_name("belief_kernel.h").read_bytes()).hexdigest()[:12]
    try:
        cpp_extension.load(
            name=f"activeloc_belief_{_cpu_key()}",
            sources=[str(SOURCE)],
            extra_cflags=[*_FLAGS, *defines, f"-DACTIVELOC_HEADER={header}"],
            extra_ldflags=["-fopenmp"],
            is_python_module=False,
            verbose=False,
        )
    except Exception as err:  # no compiler, no ninja, a compile error, an unloadable library
        lines = [line for line in str(err).splitlines() if line.strip()]
        message = "\n".join(lines[-6:])  # the compiler's last words, not the whole build log
        _OUTCOME.append(BuildError(f"building the C++ belief kernel failed: {message}"))
        raise _OUTCOME[0] from err
    _register_fake()
    _OUTCOME.append(None)


def _cpp_extension():
    # Importing it logs a warning when no CUDA toolkit is found; this build never needs one.
    log = logging.getLogger("torch.utils.cpp_extension")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        from torch.utils import cpp_extension
    finally:
        log.setLevel(level)
    return cpp_extension


def _register_fake():
    # The op only writes its out-arguments: under torch.compile's tracing there is nothing to do.
    if not hasattr(torch.library, "register_fake"):
        return
    for op in ("activeloc::measure", "activeloc::detection", "activeloc::segment_blocked"):
        try:
            torch.library.register_fake(op, _no_output)
        except RuntimeError:  # already registered in this process
            pass


def _no_output(*args, **kwargs):
    return None


_WARNED = False


def available() -> bool:
    """Whether the kernel builds and loads here; the first failure in a process warns once."""
    global _WARNED
    try:
        load()
        return True
    except BuildError as err:
        if not _WARNED:
            _WARNED = True
            warnings.warn(f"{err}; the belief step runs in torch instead", stacklevel=2)
        return False


def measure(
    lb,
    robot,
    centres,
    z,
    out,
    cells,
    image_mean,
    noise_std,
    field_kind,
    periodic,
    stats=None,
    detected=None,
    detection=None,
    centroid=None,
):
    """Run the op on a flat batch ``lb`` (n, m, G, G) measured from ``robot`` (n, 2) with ``z``
    (n, m); ``centres`` (G,) are the cell centres along either axis, ``field_kind`` 1 for the
    bearing (polynomial atan2) and 2 for the range (hypot) field. All contiguous float32 CPU
    tensors. Writes ``out`` (like ``lb``), ``cells`` (the argmax (row, col), int64 (n, m, 2)),
    ``image_mean`` (n,) and ``stats`` (n, m, 6: the fields of
    :class:`~activeloc.belief.BeliefStatistics`), each unless it is None.

    ``detected`` (n, m) bool and ``detection`` (n, G, G), given together: the update with
    detections and misses of :func:`activeloc.belief.sensing_measurement_step` (``z`` of a
    missed target is not read). ``centroid`` (n, m, 2) float32, unless None, receives the mean
    (row, col) of each target's maximal cells: its ``cells`` where the maximum is unique.
    """
    load()
    empty = lb.new_empty(0)
    scale = -0.5 / float(noise_std) ** 2
    torch.ops.activeloc.measure(
        lb,
        robot,
        centres,
        z,
        scale,
        field_kind,
        bool(periodic),
        out,
        cells,
        image_mean if image_mean is not None else empty,
        stats if stats is not None else empty,
        detected,
        detection,
        centroid,
    )


def detection(sensing, robot, heading, discs, centres, out):
    """Every cell's detection probability ``q(v)`` (:func:`activeloc.world.detection_plane`)
    into ``out`` (n, G, G), for the :class:`~activeloc.world.SensingParams` ``sensing``, robots
    ``robot`` (n, 2) with ``heading`` (n,) among ``discs`` (n, K, 3), on the grid whose cell
    centres along either axis are ``centres`` (G,). Contiguous float32 CPU tensors."""
    load()
    torch.ops.activeloc.detection(
        robot,
        heading,
        discs,
        centres,
        None if sensing.max_range is None else float(sensing.max_range),
        None if sensing.fov is None else float(sensing.fov),
        bool(sensing.line_of_sight),
        float(sensing.detection_prob),
        None if sensing.detection_decay is None else float(sensing.detection_decay),
        out,
    )


def segment_blocked(robot, points, discs, out):
    """:func:`activeloc.world.segment_blocked` into ``out`` (n, P) bool: whether the segment from
    each robot (n, 2) to each of its points (n, P, 2) crosses one of its discs (n, K, 3).
    Contiguous float32 CPU tensors; the same float32 formula, so the same answers."""
    load()
    torch.ops.activeloc.segment_blocked(robot, points, discs, out)


def predict(lb, taps, out):
    """The Bayes prediction of :func:`activeloc.belief.predict` on planes ``lb`` (n, G, G) into
    ``out`` (n, G, G), with the blur's 1-D kernel ``taps`` (2 r + 1,), r < G. Contiguous
    float32 CPU tensors."""
    load()
    torch.ops.activeloc.predict(lb, taps, out)
