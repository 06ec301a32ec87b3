"""Bayesian histogram filters as pure tensor functions.

A belief is a stack of log histograms ``log_belief`` of shape (*B, m, G, G): one G x G grid per
target, **row = y, column = x**, cell (r, c) centred at ((c + 0.5) L / G, (r + 0.5) L / G). It is
kept max-normalized (max over the cells of each target = 0), the log-space form of the paper's
"normalize so that the max is 1"; ``exp(log_belief)`` is the paper's histogram H.

None of these functions mutates its inputs.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F

from activeloc.buffers import BufferPool
from activeloc.sensors import SensorModel

__all__ = [
    "cell_centers",
    "uniform_log_belief",
    "normalize",
    "update",
    "filter_update",
    "estimate",
    "belief_image",
    "image_mean",
    "entropy",
    "statistics",
    "statistics_tensor",
    "BeliefStatistics",
    "predict",
    "gaussian_kernel1d",
    "blur_matrix",
    "make_prediction",
    "KernelConfig",
    "measurement_step",
    "sensing_measurement_step",
    "make_measurement_step",
    "BELIEF_KERNELS",
]

# Beliefs that exp() underflows to zero come back from the linear-space blur as zeros; log(0) is
# -inf, so the prediction step floors the blurred histogram at the smallest normal float32.
_TINY = torch.finfo(torch.float32).tiny


def _exp_floor(dtype: torch.dtype) -> int:
    """The least log-value whose ``exp`` is a normal float of ``dtype`` (-87 for float32)."""
    return math.ceil(math.log(torch.finfo(dtype).tiny))


def _exp_(x: torch.Tensor) -> torch.Tensor:
    """``exp`` of ``x`` in place, with the results below ``exp(floor)`` set to exactly 0.

    torch's CPU ``exp`` takes a slow path for inputs whose result underflows (3x the time of the
    whole pass on a belief whose cells are mostly below -87 after the shift by the maximum, as
    beliefs are after a few steps), so ``x`` is clamped at :func:`_exp_floor` first and the
    clamped cells are zeroed after (with a margin of one unit in the log, above any rounding of
    the threshold): the same values as ``exp`` except that a cell in (-87.3, -86] gives 0
    instead of < 5e-38 against the maximal cell's 1, so a single-cell belief keeps its spread
    and entropy exactly 0."""
    floor = _exp_floor(x.dtype)
    return F.threshold_(x.clamp_min_(floor).exp_(), math.exp(floor + 1), 0.0)


def cell_centers(grid_size: int, area_size: float, device=None, dtype=torch.float32):
    """Cell-centre coordinates (G,) along one axis: ``(i + 0.5) L / G``."""
    cell = area_size / grid_size
    return (torch.arange(grid_size, device=device, dtype=dtype) + 0.5) * cell


def uniform_log_belief(batch_shape, num_targets: int, grid_size: int, device=None):
    """The uninformed prior: every cell equally likely (log 1 = 0) -> (*B, m, G, G)."""
    return torch.zeros(
        (*batch_shape, num_targets, grid_size, grid_size), device=device, dtype=torch.float32
    )


def normalize(log_belief: torch.Tensor) -> torch.Tensor:
    """Shift each target's log histogram so that its maximum is 0."""
    return log_belief - log_belief.amax(dim=(-2, -1), keepdim=True)


def update(log_belief: torch.Tensor, log_likelihood: torch.Tensor) -> torch.Tensor:
    """One Bayes update in log space: ``normalize(l + log f)`` (reference form)."""
    return normalize(log_belief + log_likelihood)


def filter_update(
    log_belief: torch.Tensor,
    field: torch.Tensor,
    z: torch.Tensor,
    sensor: SensorModel,
    noise_std: float,
) -> torch.Tensor:
    """Fused measurement update: ``normalize(log_belief + log f(z | v))`` -> (*B, m, G, G).

    ``field`` (*B, G, G) is the sensor's noiseless measurement from the robot to every cell (one
    per env, shared by the targets), ``z`` (*B, m) the noisy measurements. On the CPU the batch is
    processed a few envs at a time (as in :func:`measurement_step`), so the temporaries stay
    small; the input is left untouched (rollouts keep every step's belief).
    """
    lb, batch = _flat(log_belief, 3)
    n, m, G = lb.shape[0], lb.shape[1], lb.shape[-1]
    fields = field.expand(*batch, *field.shape[-2:]).reshape(n, *field.shape[-2:])
    zs = z.expand(*batch, m).reshape(n, m)
    chunks = _chunks(n, m * G * G, lb.device)
    if len(chunks) == 1:
        return _update(lb, fields, zs, sensor, noise_std, centroid=False)[0].view(log_belief.shape)
    out = torch.empty(lb.shape, dtype=lb.dtype, device=lb.device)
    for s in chunks:
        out[s] = _update(lb[s], fields[s], zs[s], sensor, noise_std, centroid=False)[0]
    return out.view(log_belief.shape)


def estimate(log_belief: torch.Tensor, area_size: float, method: str = "argmax") -> torch.Tensor:
    """Point estimate of every target -> (*B, m, 2) as (x, y).

    ``argmax``: centre of the most likely cell (the paper); where several cells share the
    maximum, the centroid of their centres (:func:`_argmax_cells`), the posterior mean of a
    belief that is flat on them, so a belief that no measurement has touched (a target never
    detected) is estimated at the middle of the region not yet ruled out, not at its first cell.
    ``mean``: posterior mean of the histogram. ``corner``: the authors' code, lower-left corner of
    the most likely cells, averaged over ties.
    """
    G = log_belief.shape[-1]
    cell = area_size / G
    if method == "argmax":
        row, col, _ = _argmax_cells(log_belief, centroid=True)
        return _cell_centres(row, col, cell, log_belief.dtype)
    coords = torch.arange(G, device=log_belief.device, dtype=log_belief.dtype)
    if method == "mean":
        w = _exp_(log_belief - log_belief.amax(dim=(-2, -1), keepdim=True))
        offset = 0.5
    elif method == "corner":
        w = (log_belief == log_belief.amax(dim=(-2, -1), keepdim=True)).to(log_belief.dtype)
        offset = 0.0
    else:
        raise ValueError(f"estimator must be 'argmax', 'mean' or 'corner', got {method!r}")
    total = w.sum(dim=(-2, -1))
    x = (w.sum(-2) * coords).sum(-1) / total
    y = (w.sum(-1) * coords).sum(-1) / total
    return torch.stack((x, y), -1).add_(offset).mul_(cell)


def belief_image(log_belief: torch.Tensor) -> torch.Tensor:
    """Paper's image ``I = sum_i H_i`` scaled to [0, 1]: (*B, m, G, G) -> (*B, G, G)."""
    img = log_belief.exp().sum(-3)
    return img / img.amax(dim=(-2, -1), keepdim=True)


def image_mean(log_belief: torch.Tensor) -> torch.Tensor:
    """Mean pixel intensity of :func:`belief_image` -> (*B,), without storing the image."""
    lb, batch = _flat(log_belief, 3)
    chunks = _chunks(lb.shape[0], math.prod(lb.shape[1:]), lb.device)
    if len(chunks) == 1:
        return _image_mean(lb).view(batch)
    out = torch.empty(lb.shape[0], dtype=lb.dtype, device=lb.device)
    for s in chunks:
        out[s] = _image_mean(lb[s])
    return out.view(batch)


def entropy(log_belief: torch.Tensor) -> torch.Tensor:
    """Entropy (nats) of each normalized histogram: (*B, m, G, G) -> (*B, m).

    With ``h = exp(l - max l)`` and ``Z = sum h``, ``H = log Z - sum_v h(v) (l(v) - max l) / Z``:
    one ``exp`` pass (:func:`_exp_`) and no ``log p``; cells where ``h`` underflows to 0 add 0
    (the limit of ``p log p``; the filter's log-likelihoods are finite, so no ``0 * inf``). 0
    for a single cell, ``log G^2`` for the uniform histogram.
    """
    flat = log_belief.flatten(-2)
    shifted = flat - flat.amax(-1, keepdim=True)
    h = _exp_(shifted.clone())
    z = h.sum(-1)
    return z.log() - (h * shifted).sum(-1) / z


class BeliefStatistics(NamedTuple):
    mean: torch.Tensor  # (*B, m, 2): (x, y), world units
    std: torch.Tensor  # (*B, m, 2): standard deviations along x and y
    corr: torch.Tensor  # (*B, m): x-y correlation in [-1, 1], 0 where a std is 0
    entropy: torch.Tensor  # (*B, m): nats, as :func:`entropy`


def statistics(log_belief: torch.Tensor, area_size: float) -> BeliefStatistics:
    """Posterior mean, standard deviations, correlation and entropy of each normalized histogram.

    Every cell counts at its centre. One ``exp`` pass serves the moments and the entropy, and
    the only full-size tensor made is ``h`` (the shifted ``exp``, computed in place): the entropy
    reads ``sum h log_belief`` as a dot product instead of a product tensor.
    """
    G = log_belief.shape[-1]
    coords = cell_centers(G, area_size, log_belief.device, log_belief.dtype)  # (G,)
    top = log_belief.amax((-2, -1), keepdim=True)  # (*B, m, 1, 1)
    h = _exp_(log_belief - top)  # the sums below are divided by z, not h itself
    hy = h.sum(-1)  # (*B, m, G): unnormalized marginal of y (rows)
    z = hy.sum(-1)  # (*B, m), >= 1 (the maximal cell is exp(0))
    py, px = hy / z.unsqueeze(-1), h.sum(-2) / z.unsqueeze(-1)
    mx, my = (px * coords).sum(-1), (py * coords).sum(-1)
    dx = coords - mx.unsqueeze(-1)  # (*B, m, G); centred sums: no cancellation in the variances
    dy = coords - my.unsqueeze(-1)
    vx, vy = (px * dx * dx).sum(-1), (py * dy * dy).sum(-1)
    # Row r is y, column c is x: cov = sum_rc dy_r p_rc dx_c, a matrix-vector product per plane.
    cov = ((h @ dx.unsqueeze(-1)).squeeze(-1) * dy).sum(-1) / z
    sx, sy = vx.sqrt(), vy.sqrt()
    denom = sx * sy
    corr = torch.where(denom > 0, cov / denom.clamp_min(_TINY), torch.zeros_like(cov))
    # H = log z - sum h (log_belief - top) / z, with the dot product taken over each plane
    dot = torch.linalg.vecdot(h.flatten(-2), log_belief.flatten(-2))  # (*B, m)
    ent = z.log() - dot / z + top.flatten(-3)
    return BeliefStatistics(
        torch.stack((mx, my), -1), torch.stack((sx, sy), -1), corr.clamp(-1.0, 1.0), ent
    )


def statistics_tensor(log_belief: torch.Tensor, area_size: float) -> torch.Tensor:
    """:func:`statistics` as one tensor (*B, m, 6): mean x, mean y, std x, std y, correlation,
    entropy (the order of :class:`BeliefStatistics`)."""
    st = statistics(log_belief, area_size)
    return torch.cat((st.mean, st.std, st.corr.unsqueeze(-1), st.entropy.unsqueeze(-1)), -1)


def gaussian_kernel1d(std_cells: float, device=None) -> torch.Tensor:
    """Normalized 1-D Gaussian kernel with radius ceil(3 std), at least 1 cell."""
    radius = max(1, math.ceil(3.0 * std_cells))
    x = torch.arange(-radius, radius + 1, device=device, dtype=torch.float32)
    k = torch.exp(-0.5 * (x / std_cells) ** 2)
    return k / k.sum()


def predict(log_belief: torch.Tensor, motion_std: float, area_size: float) -> torch.Tensor:
    """Bayes prediction for Brownian targets: blur each histogram with N(0, motion_std^2 I).

    The blur is separable (rows then columns) and reflects at the border, matching targets that
    reflect off the area's walls. Returns a max-normalized log belief of the same shape.

    Each axis is one matrix product with :func:`blur_matrix` (the kernel with the walls' mirror
    images folded in): ``K @ H @ K^T``.
    """
    G = log_belief.shape[-1]
    K = blur_matrix(G, motion_std * G / area_size, log_belief.device)
    shape = log_belief.shape
    h = normalize(log_belief).exp().reshape(-1, G, G)
    h = torch.matmul(torch.matmul(K, h), K.transpose(0, 1))
    return normalize(h.clamp_min_(_TINY).log_().reshape(shape))


def make_prediction(motion_std: float, area_size: float, grid_size: int, kernel: str = "torch"):
    """:func:`predict` bound to its parameters: ``fn(log_belief, out=None)``.

    ``kernel="cpp"``: the C++ op ``activeloc.predict`` (CPU; the blur as two passes of the
    kernel's taps instead of two products with the G x G blur matrix), where the kernel's
    radius is below G (a wider blur mirrors more than once: the torch form); ``out``, a
    contiguous float32 tensor of the belief's shape, receives it. Any other ``kernel``: the
    torch form, which ignores ``out``. The two agree within float rounding.
    """
    taps = gaussian_kernel1d(motion_std * grid_size / area_size)
    if kernel == "cpp" and taps.numel() // 2 < grid_size:
        fn = functools.partial(_predict_cpp, taps)
        fn.kernel = "cpp"
        return fn
    fn = functools.partial(_predict_torch, motion_std, area_size)
    fn.kernel = "torch"
    return fn


def _predict_torch(motion_std, area_size, log_belief, out=None):
    return predict(log_belief, motion_std, area_size)


def _predict_cpp(taps, log_belief, out=None):
    from activeloc import belief_cpu

    G = log_belief.shape[-1]
    lb = log_belief.contiguous()
    out = _out_for(out, lb)
    belief_cpu.predict(lb.view(-1, G, G), taps, out.view(-1, G, G))
    return out


@functools.lru_cache(maxsize=8)
def blur_matrix(grid_size: int, std_cells: float, device=None) -> torch.Tensor:
    """(G, G) matrix of the 1-D Gaussian blur with mirror images about the outer cell edges.

    ``(K @ h)[i] = sum_t k[t] h[mirror(i + t - r)]``: the walls lie on the outer cell edges, so
    cell i has images at -1 - i, 2G - 1 - i, ... (the grid extended with period 2G, any radius
    r). torch's "reflect" padding mirrors about the edge cells' centres instead and drops the
    edge cells' images: a belief at a wall would lose mass there, and a blur wider than the grid
    would drift it to the far wall. Rows sum to 1 (no mass is lost at the walls).
    """
    k = gaussian_kernel1d(std_cells, device=device)
    radius = k.numel() // 2
    n = grid_size
    out = torch.arange(n, device=device).repeat_interleave(k.numel())
    src = out + torch.arange(-radius, radius + 1, device=device).repeat(n)
    src = src.remainder(2 * n)
    src = torch.where(src < n, src, 2 * n - 1 - src)
    K = torch.zeros(n, n, device=device, dtype=torch.float32)
    return K.index_put_((out, src), k.repeat(n), accumulate=True)


# ------------------------------------------------------------------------- the measurement step
@dataclass(frozen=True, eq=False)
class KernelConfig:
    """What every measurement-step kernel of one env shares, fixed for the env's lifetime.

    ``sensor`` gives the field and the residual's periodicity, ``noise_std`` the likelihood's
    width, ``area_size`` and ``grid_size`` the grid (its cell centres, ``centers`` (G,) on
    ``device``, are derived), ``estimator`` the point estimate (``"argmax"``, ``"mean"`` or
    ``"corner"``, see :func:`estimate`). A new option of the kernels is one more field here.
    """

    sensor: SensorModel
    noise_std: float
    area_size: float
    grid_size: int
    estimator: str = "argmax"
    device: torch.device | str | None = None
    centers: torch.Tensor = dataclasses.field(init=False, repr=False)

    def __post_init__(self):
        if self.estimator not in _ESTIMATORS:
            raise ValueError(
                f"estimator must be 'argmax', 'mean' or 'corner', got {self.estimator!r}"
            )
        if not (isinstance(self.noise_std, (int, float)) and self.noise_std > 0):
            raise ValueError(f"noise_std must be a number > 0, got {self.noise_std!r}")
        if isinstance(self.grid_size, bool) or not isinstance(self.grid_size, int):
            raise ValueError(f"grid_size must be an integer >= 1, got {self.grid_size!r}")
        if self.grid_size < 1:
            raise ValueError(f"grid_size must be an integer >= 1, got {self.grid_size!r}")
        xs = cell_centers(self.grid_size, self.area_size, device=self.device)
        object.__setattr__(self, "centers", xs)

    def field(self, robot: torch.Tensor, fused: bool = False) -> torch.Tensor:
        """The sensor's noiseless field from ``robot`` (*B, 2) to every cell -> (*B, G, G).

        ``fused``: the sensor's :meth:`~activeloc.sensors.SensorModel.fused_field`, the form the
        compiled kernel uses.
        """
        fn = self.sensor.fused_field if fused else self.sensor.field
        return fn(robot, self.centers, self.centers)


def measurement_step(
    config: KernelConfig,
    log_belief: torch.Tensor,
    robot: torch.Tensor,
    z: torch.Tensor,
    need_image_mean: bool = False,
    out: torch.Tensor | None = None,
):
    """Update with ``z`` (*B, m) taken at ``robot`` (*B, 2), then estimate (the env's hot path).

    Returns ``(log_belief (*B, m, G, G), estimate (*B, m, 2), image_mean (*B,) or None)``, the same
    as :func:`filter_update`, :func:`estimate` and :func:`image_mean` in a row. ``out``, if given,
    is a contiguous float32 tensor of the belief's shape that receives the new belief (and is
    returned as it); it must not overlap ``log_belief``.

    The batch is processed a few envs at a time (about 2**18 cells on the CPU), so that the
    temporaries stay in cache; the field (the sensor's atan2 / hypot over the grid) is computed
    once per env and only the residual per target. :func:`make_measurement_step` returns this
    function, or its compiled form, bound to one ``config``.
    """
    return _run_chunks(_measure_chunk, None, config, log_belief, robot, z, need_image_mean, out)


def sensing_measurement_step(
    config: KernelConfig,
    log_belief: torch.Tensor,
    robot: torch.Tensor,
    z: torch.Tensor,
    detected: torch.Tensor,
    detection: torch.Tensor,
    need_image_mean: bool = False,
    out: torch.Tensor | None = None,
):
    """:func:`measurement_step` with detections and misses (worlds of :mod:`activeloc.world`).

    ``detected`` (*B, m) says which targets gave a measurement, ``detection`` (*B, G, G) is
    each cell's detection probability ``q(v) = p_d(|v - p|) visible(v)`` from ``robot``. A
    detected target's belief is multiplied by ``q(v) f(z | v)``, a missed one's by ``1 - q(v)``
    (both floored at :data:`activeloc.world.SENSING_FLOOR`; ``z`` of a missed target is
    ignored). Returns what :func:`measurement_step` returns.
    """
    batch, (m, G) = log_belief.shape[:-3], log_belief.shape[-3:-1]
    n = math.prod(batch)
    det = detected.expand(*batch, m).reshape(n, m)
    q = detection.expand(*batch, G, G).reshape(n, G, G)
    return _run_chunks(
        _sense_chunk, None, config, log_belief, robot, z, need_image_mean, out, extra=(det, q)
    )


def _sense_chunk(config: KernelConfig, lb, robot, z, detected, q, need_image_mean, fused=False):
    """One chunk of :func:`sensing_measurement_step`: (n, m, G, G) and its per-env planes
    (``fused``: on the sensor's fused field, the C++ kernel's)."""
    field = config.field(robot, fused=fused)
    return _measure_field(config, lb, field, z, need_image_mean, sensing=(detected, q))


BELIEF_KERNELS = ("auto", "cpp", "torch", "compile")


def make_detection(sensing, grid_size: int, area_size: float, kernel: str = "torch"):
    """Every cell's detection probability ``q(v)``: ``fn(robot (*B, 2), heading (*B,),
    discs (*B, K, 3)) -> (*B, G, G)`` (:func:`activeloc.world.detection_plane`), for the
    :class:`~activeloc.world.SensingParams` ``sensing``.

    ``kernel`` as in :func:`make_measurement_step`: ``"cpp"`` is the C++ op of
    :mod:`activeloc.belief_cpu` (raises :class:`~activeloc.belief_cpu.BuildError` if it cannot
    be built), ``"auto"`` the same where it builds (else the torch form), on CPU tensors; other
    tensors, and the other kernels, get the torch form. The C++ op decides a cell's visibility
    as the torch form does except within float rounding of an edge of the range, the field of
    view or a disc's shadow, where either answer is right; ``fn.kernel`` names the kernel.
    """
    from activeloc.world import detection_plane

    if kernel not in BELIEF_KERNELS:
        raise ValueError(f"belief_kernel must be one of {list(BELIEF_KERNELS)}, got {kernel!r}")
    if kernel in ("cpp", "auto"):
        from activeloc import belief_cpu

        if kernel == "cpp":
            belief_cpu.load()
        if kernel == "cpp" or belief_cpu.available():
            return _named(_CppDetection(sensing, grid_size, area_size), "cpp")
    fn = functools.partial(detection_plane, sensing, grid_size=grid_size, area_size=area_size)
    return _named(fn, "torch")


class _CppDetection:
    """:func:`make_detection`'s C++ form (a class, so that an env holding it pickles).

    Its planes come from a small :class:`~activeloc.buffers.BufferPool` (a fresh plane of the
    batch's size would fault in every page at every step); the pool is not pickled."""

    def __init__(self, sensing, grid_size: int, area_size: float):
        self.sensing, self.grid_size, self.area_size = sensing, grid_size, area_size
        self.centers = cell_centers(grid_size, area_size)
        self._pool = BufferPool(size=2)

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k != "_pool"}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._pool = BufferPool(size=2)

    def __call__(self, robot, heading, discs):
        from activeloc import belief_cpu
        from activeloc.world import detection_plane

        G = self.grid_size
        if robot.device.type != "cpu":
            return detection_plane(self.sensing, robot, heading, discs, G, self.area_size)
        batch = robot.shape[:-1]
        n, f32 = math.prod(batch), torch.float32
        r = robot.reshape(n, 2).to(f32).contiguous()
        h = heading.reshape(n).to(f32).contiguous()
        d = discs.reshape(n, *discs.shape[-2:]).to(f32).contiguous()
        out = self._pool.get((n, G, G))
        belief_cpu.detection(self.sensing, r, h, d, self.centers, out)
        return out.view(*batch, G, G)


def make_measurement_step(config: KernelConfig, kernel: str = "torch"):
    """:func:`measurement_step` bound to ``config``: ``step(log_belief, robot, z,
    need_image_mean=False, out=None, stats_out=None)`` with the same returns; a ``stats_out``
    tensor (*B, m, 6) receives the new belief's :func:`statistics_tensor`.

    ``kernel`` picks how the step runs:

    * ``"torch"``: the torch step above (any device, any sensor).
    * ``"cpp"``: the C++ op of :mod:`activeloc.belief_cpu` (CPU, the bearing and range sensors:
      :func:`_kernel_kinds`); one read of the belief and one write of the output per step.
      Raises :class:`~activeloc.belief_cpu.BuildError` if it cannot be built here.
    * ``"compile"``: ``torch.compile``d kernels, per chunk of a few envs on the CPU, one for the
      whole batch on other devices (one launch; memory bandwidth is the bound). Falls back to
      the torch step, with a warning, where compiling fails at the first call.
    * ``"auto"``: on the CPU the C++ op where it serves the sensor (it was the faster at every
      size ``benchmarks/env_throughput.py --kernel-sizes`` tried, 1.3x at 2,048 belief cells
      to 5x at 4e7), else the torch step. If the op cannot be built, a warning (once per
      process) and the torch step.

    Results agree with the torch step within rounding (the bearing field of the C++ and compiled
    paths is :func:`~activeloc.sensors.poly_atan2`).
    """
    if kernel not in BELIEF_KERNELS:
        raise ValueError(f"belief_kernel must be one of {list(BELIEF_KERNELS)}, got {kernel!r}")
    eager = functools.partial(measurement_step, config)
    cpu = torch.device(config.centers.device).type == "cpu"
    serves = cpu and _kernel_kinds(config.sensor) is not None
    if kernel == "auto":
        from activeloc import belief_cpu

        kernel = "cpp" if serves and belief_cpu.available() else "torch"
    if kernel == "torch":
        return _named(_WithStats(eager, config), "torch")
    if kernel == "cpp":
        if not serves:
            where = "a CPU env" if not cpu else f"the sensor {type(config.sensor).__name__}"
            raise ValueError(
                f"belief_kernel='cpp' serves the bearing and range sensors on the CPU, not "
                f"{where}; use 'torch' or 'compile'"
            )
        from activeloc import belief_cpu

        belief_cpu.load()
        return _named(functools.partial(_run_cpu_kernel, config), "cpp")
    state = {"fn": _inductor_step(config, cpu)}

    def run(log_belief, robot, z, need_image_mean=False, out=None):
        try:
            return state["fn"](log_belief, robot, z, need_image_mean, out)
        except Exception as err:  # e.g. no C++ compiler for inductor at first call
            if state["fn"] is eager:
                raise
            warnings.warn(f"torch.compile failed ({err}); using the torch step", stacklevel=2)
            state["fn"] = eager
            step.kernel = "torch"
            return eager(log_belief, robot, z, need_image_mean, out)

    step = _named(_WithStats(run, config), "compile")
    return step


class _WithStats:
    """``step`` with the keyword ``stats_out`` (*B, m, 6): filled with the new belief's
    :func:`statistics_tensor` (a pass of its own; the C++ kernel makes them in its pass). A
    class rather than a closure, so that an env holding it pickles."""

    def __init__(self, step, config: KernelConfig):
        self.step, self.config = step, config

    def __call__(
        self, log_belief, robot, z, need_image_mean=False, out=None, stats_out=None, sensing=None
    ):
        if sensing is None:
            result = self.step(log_belief, robot, z, need_image_mean, out)
        else:
            result = sensing_measurement_step(
                self.config, log_belief, robot, z, *sensing, need_image_mean, out
            )
        if stats_out is not None:
            stats_out.copy_(statistics_tensor(result[0], self.config.area_size))
        return result


def _named(step, kernel: str):
    """``step`` with the name of the kernel it runs as ``step.kernel``."""
    step.kernel = kernel
    return step


def _inductor_step(config: KernelConfig, cpu: bool):
    """The ``torch.compile``d step: per chunk of a few envs on the CPU, whole batch elsewhere."""
    import torch._inductor.config as inductor_config

    options = {}
    # By default inductor inlines the long residual expression into every pass that reads the
    # updated belief (max, normalize, argmax, image), recomputing it once per pass.
    if hasattr(inductor_config, "realize_opcount_threshold"):
        options["realize_opcount_threshold"] = 4

    def comp(fn, **kw):
        return torch.compile(_own_code(fn), dynamic=False, **kw)

    if cpu:
        return functools.partial(
            _run_fused, comp(_fused_field), comp(_measure_into, options=options), config
        )
    return functools.partial(_run_chunks, comp(_measure_chunk, options=options), math.inf, config)


def _own_code(fn):
    """A copy of ``fn`` with a code object of its own.

    Dynamo keeps compiled graphs, and its recompile limit (8), per code object; each env needs
    two (reset without the image mean, step with it) for its shapes, so envs sharing one code
    object would fall back to eager from the fifth env on.
    """
    return types.FunctionType(
        fn.__code__.replace(), fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__
    )


# ------------------------------------------------------------------------------ hot-path helpers
# Cells of one eager CPU chunk: 2**18 float32 cells = 1 MiB per temporary (one env at m = 4,
# G = 200); on the loaded 2-core machine 2**20 was 30% slower. Accelerators pay per launch
# instead, so their chunks only bound the temporaries (2**28 cells = 1 GiB each).
_CHUNK_CELLS = 1 << 18
_DEVICE_CHUNK_CELLS = 1 << 28
_ESTIMATORS = ("argmax", "mean", "corner")


def _chunks(n: int, cells_per_item: int, device: torch.device, budget=None) -> list[slice]:
    """Slices of the leading dim of a flat batch of ``n`` items, ``budget`` cells or fewer each.

    ``budget`` None means the device's default; an item larger than it is a chunk of its own.
    """
    if budget is None:
        budget = _CHUNK_CELLS if device.type == "cpu" else _DEVICE_CHUNK_CELLS
    if n * cells_per_item <= budget:
        return [slice(0, n)]
    step = max(1, int(budget) // max(1, cells_per_item))
    return [slice(s, min(s + step, n)) for s in range(0, n, step)]


def _flat(x: torch.Tensor, event_dims: int):
    """``x`` (*B, ...) as (N, ...) with the ``event_dims`` trailing dims kept, and ``B``."""
    batch = x.shape[: x.dim() - event_dims]
    return x.reshape(-1, *x.shape[x.dim() - event_dims :]), batch


def _argmax_cells(x: torch.Tensor, centroid: bool = False):
    """Row, column and value of each plane's first maximal cell (row-major): (..., G, G) -> (...).

    Same answer as ``x.flatten(-2).argmax(-1)`` (NaN counts as the maximum in both), from one
    vectorized pass for the row maxima plus work on a single row per plane (torch's full-plane
    argmax is an unvectorized pass).

    ``centroid``: where several cells share a plane's maximum, its row and column are instead
    the mean row and column of those cells (float; the C++ kernel's ``centroid``). Uniqueness is
    read off the row maxima and the first maximal row, so a plane with a unique maximum costs
    O(G) more; only the others are scanned whole.
    """
    row_max = x.amax(-1)  # (..., G)
    peak, row = row_max.max(-1)  # first row holding the maximum
    line = x.gather(-2, row[..., None, None].expand(*row.shape, 1, x.shape[-1]))  # (..., 1, G)
    col = line.squeeze(-2).argmax(-1)
    if not centroid:
        return row, col, peak
    top = peak[..., None]
    shared = ((row_max == top).sum(-1) > 1) | ((line.squeeze(-2) == top).sum(-1) > 1)
    dtype = x.dtype if x.is_floating_point() else torch.float32
    if torch.compiler.is_compiling():  # no data-dependent shapes: every plane's mean
        mean_row, mean_col = _mean_peak_cells(x, peak)
        row = torch.where(shared, mean_row.to(dtype), row.to(dtype))
        return row, torch.where(shared, mean_col.to(dtype), col.to(dtype)), peak
    if not bool(shared.any()):
        return row, col, peak
    G = x.shape[-1]
    where = shared.reshape(-1).nonzero().squeeze(-1)
    mean_row, mean_col = _mean_peak_cells(x.reshape(-1, G, G)[where], peak.reshape(-1)[where])
    row, col = row.reshape(-1).to(dtype), col.reshape(-1).to(dtype)  # int -> float: new tensors
    row[where], col[where] = mean_row.to(dtype), mean_col.to(dtype)
    return row.view(peak.shape), col.view(peak.shape), peak


def _mean_peak_cells(x: torch.Tensor, peak: torch.Tensor):
    """Mean row and column (float64) of the cells of each plane of ``x`` equal to ``peak``."""
    G = x.shape[-1]
    mask = (x == peak[..., None, None]).to(torch.float64)
    count = mask.sum((-2, -1))
    idx = torch.arange(G, device=x.device, dtype=torch.float64)
    return (mask.sum(-1) * idx).sum(-1) / count, (mask.sum(-2) * idx).sum(-1) / count


def _cell_centres(row: torch.Tensor, col: torch.Tensor, cell: float, dtype) -> torch.Tensor:
    return torch.stack((col, row), -1).to(dtype).add_(0.5).mul_(cell)


def _update(lb, field, z, sensor: SensorModel, noise_std: float, sensing=None, centroid=True):
    """One chunk's ``normalize(lb + log f)`` and its estimate cells (:func:`_argmax_cells`, with
    the centroid of tied maxima unless ``centroid`` is False): (n, m, G, G) -> 3 tensors.

    ``sensing``: None, or (detected (n, m), detection probability q (n, G, G)) for
    :func:`sensing_measurement_step`'s update: ``+ log q + log f`` where detected, else
    ``+ log(1 - q)`` (both floored)."""
    r = sensor.squared_residual(field.unsqueeze(-3), z[..., None, None])  # (n, m, G, G)
    if sensing is not None:
        from activeloc.world import sensing_log_factors

        detected, q = sensing
        log_det, log_miss = sensing_log_factors(q)  # (n, G, G) each
        detect = r.mul_(-0.5 / noise_std**2).add_(log_det.unsqueeze(-3))
        u = lb + torch.where(detected[..., None, None], detect, log_miss.unsqueeze(-3))
        row, col, peak = _argmax_cells(u, centroid)
        return u.sub_(peak[..., None, None]), row, col
    same = (r.dtype, r.shape) == (lb.dtype, lb.shape)  # then in place: one temporary fewer
    u = torch.add(lb, r, alpha=-0.5 / noise_std**2, out=r if same else None)
    # subtracting the max moves no cell past the maximum, and keeps the maximal cells' ties
    row, col, peak = _argmax_cells(u, centroid)
    return u.sub_(peak[..., None, None]), row, col


def _image_mean(lb: torch.Tensor) -> torch.Tensor:
    # Clamped at log(tiny): torch's CPU exp is far slower on inputs whose result underflows, and
    # most cells of a belief are below -87 after a few steps; the image, whose maximum is >= 1,
    # changes by less than m G^2 * 1.2e-38.
    img = lb.clamp_min(_exp_floor(lb.dtype)).exp_().sum(-3)
    return img.mean(dim=(-2, -1)) / img.amax(dim=(-2, -1))


def _measure_chunk(config: KernelConfig, lb, robot, z, need_image_mean):
    """:func:`measurement_step` on a flat batch (n, m, G, G): pure, so it can be compiled."""
    return _measure_field(config, lb, config.field(robot), z, need_image_mean)


def _measure_field(config: KernelConfig, lb, field, z, need_image_mean, sensing=None):
    """Update, estimate and image mean of a flat batch from its precomputed ``field``
    (``sensing``: as :func:`_update`'s)."""
    new, row, col = _update(lb, field, z, config.sensor, config.noise_std, sensing)
    if config.estimator == "argmax":
        est = _cell_centres(row, col, config.area_size / lb.shape[-1], lb.dtype)
    else:
        est = estimate(new, config.area_size, config.estimator)
    return new, est, (_image_mean(new) if need_image_mean else None)


def _flat_inputs(log_belief, robot, z):
    """The hot path's inputs as flat batches: (N, m, G, G), (N, 2), (N, m), and ``*B``."""
    lb, batch = _flat(log_belief, 3)
    n, m = lb.shape[0], lb.shape[1]
    return lb, robot.expand(*batch, 2).reshape(n, 2), z.expand(*batch, m).reshape(n, m), batch


def _chunk_outputs(lb, need_image_mean, out):
    """The belief (``out`` or new), estimate and image-mean buffers a chunk loop fills."""
    n, m = lb.shape[0], lb.shape[1]
    est = torch.empty((n, m, 2), dtype=lb.dtype, device=lb.device)
    img = torch.empty(n, dtype=lb.dtype, device=lb.device) if need_image_mean else None
    return _out_for(out, lb), est, img


def _batch_shaped(new, est, img, shape, batch):
    """Flat results back to the caller's batch shape ``*B``."""
    return (
        new.view(shape),
        est.view(*batch, est.shape[-2], 2),
        img.view(batch) if img is not None else None,
    )


def _run_chunks(
    chunk_fn, chunk_cells, config, log_belief, robot, z, need_image_mean, out=None, extra=()
):
    """:func:`measurement_step` with ``chunk_fn`` (:func:`_measure_chunk`, eager or compiled,
    or :func:`_sense_chunk`) applied to chunks of at most ``chunk_cells`` cells (None: the
    device's default); ``extra``: more flat per-env tensors (N, ...) it takes, sliced alike."""
    lb, robots, zs, batch = _flat_inputs(log_belief, robot, z)
    chunks = _chunks(lb.shape[0], math.prod(lb.shape[1:]), lb.device, chunk_cells)
    if len(chunks) == 1 and out is None:
        new, est, img = chunk_fn(config, lb, robots, zs, *extra, need_image_mean)
    else:  # each chunk's result is copied out at once, so its blocks are reused by the next
        new, est, img = _chunk_outputs(lb, need_image_mean, out)
        for s in chunks:
            parts = [e[s] for e in extra]
            new[s], est[s], img_s = chunk_fn(
                config, lb[s], robots[s], zs[s], *parts, need_image_mean
            )
            if img is not None:
                img[s] = img_s
    return _batch_shaped(new, est, img, log_belief.shape, batch)


def _out_for(out: torch.Tensor | None, lb: torch.Tensor) -> torch.Tensor:
    """``out`` as a flat (N, m, G, G) view after checking it can receive the belief (or new)."""
    if out is None:
        return torch.empty(lb.shape, dtype=lb.dtype, device=lb.device)
    if out.numel() != lb.numel() or out.dtype != lb.dtype or out.device != lb.device:
        raise ValueError(
            f"out must be a {lb.dtype} tensor of {lb.numel()} elements on {lb.device}, got "
            f"{out.dtype} {tuple(out.shape)} on {out.device}"
        )
    if not out.is_contiguous():
        raise ValueError("out must be contiguous")
    return out.view(lb.shape)


def _even_chunks(n: int, cells_per_item: int, budget: int) -> list[slice]:
    """Equal slices of ``n`` items, as many items each as fit in ``budget`` cells (at least 1).

    Equal sizes (the largest divisor of ``n`` that fits): a static-shape compiled kernel is
    compiled once per shape, and a ragged last chunk would be a second compile.
    """
    fit = max(1, min(n, budget // max(1, cells_per_item)))
    step = next(d for d in range(fit, 0, -1) if n % d == 0)
    return [slice(s, s + step) for s in range(0, n, step)]


# Cells of one compiled CPU chunk: about four envs at m = 4, G = 200 (2.5 MiB per buffer, the
# chunk's passes stay in the 8 MiB L3). On 2 cores, B = 256: 1, 2 and 4 envs per chunk were
# within 10% of each other, the whole batch in one call 1.8x slower (every pass from DRAM).
_FUSED_CHUNK_CELLS = 1 << 20


def _measure_into(config: KernelConfig, lb, field, z, out, need_image_mean):
    """:func:`_measure_field`, writing the belief into ``out``: the compiled CPU kernel.

    With the copy into ``out`` inside the graph, inductor stores the normalized belief straight
    into the caller's buffer instead of a temporary.
    """
    new, est, img = _measure_field(config, lb, field, z, need_image_mean)
    out.copy_(new)
    return est, img


def _fused_field(config: KernelConfig, robot):
    return config.field(robot, fused=True)


def _run_fused(field_fn, kernel, config, log_belief, robot, z, need_image_mean, out=None):
    """:func:`measurement_step` with two compiled kernels per chunk of a few envs (CPU).

    ``field_fn`` (:func:`_fused_field`) writes the chunk's fields, ``kernel``
    (:func:`_measure_into`) updates, normalizes and estimates the chunk into its slice of the
    output. Two kernels rather than one: in one graph inductor inlines the field's long
    polynomial into each target's pass instead of storing it once.
    """
    lb, robots, zs, batch = _flat_inputs(log_belief, robot, z)
    new, est, img = _chunk_outputs(lb, need_image_mean, out)
    for s in _even_chunks(lb.shape[0], math.prod(lb.shape[1:]), _FUSED_CHUNK_CELLS):
        f = field_fn(config, robots[s])
        est[s], img_s = kernel(config, lb[s], f, zs[s], new[s], need_image_mean)
        if img is not None:
            img[s] = img_s
    return _batch_shaped(new, est, img, log_belief.shape, batch)


def _run_cpu_kernel(
    config, log_belief, robot, z, need_image_mean=False, out=None, stats_out=None, sensing=None
):
    """:func:`measurement_step` through the C++ kernel of :mod:`activeloc.belief_cpu` (CPU).

    The field comes from the kernel (the bearing's polynomial atan2 of
    :meth:`~activeloc.sensors.SensorModel.fused_field`), so the results are the compiled step's:
    within rounding of the eager step's. ``sensing``: None, or (detected (*B, m), detection
    probabilities (*B, G, G)) for :func:`sensing_measurement_step`'s update, in the same pass.
    """
    from activeloc import belief_cpu

    kinds = _kernel_kinds(config.sensor)
    if kinds is None:
        raise ValueError(f"the CPU kernel has no field and residual for {config.sensor!r}")
    if log_belief.dtype != torch.float32 or log_belief.device.type != "cpu":
        raise ValueError(
            f"the CPU kernel takes a float32 CPU belief, got {log_belief.dtype} on "
            f"{log_belief.device}"
        )
    lb, robots, zs, batch = _flat_inputs(log_belief, robot, z)
    lb = lb.contiguous()
    robots, zs = robots.to(torch.float32).contiguous(), zs.to(torch.float32).contiguous()
    n, m = lb.shape[0], lb.shape[1]
    new, est, img = _chunk_outputs(lb, need_image_mean, out)
    cells = torch.empty((n, m, 2), dtype=torch.int64)
    centroid = torch.empty((n, m, 2)) if config.estimator == "argmax" else None
    stats = None
    if stats_out is not None:
        if stats_out.shape != (*batch, m, 6) or not stats_out.is_contiguous():
            raise ValueError(
                f"stats_out must be a contiguous tensor of shape {(*batch, m, 6)}, got "
                f"{tuple(stats_out.shape)}"
            )
        stats = stats_out.view(n, m, 6)
    detected = detection = None
    if sensing is not None:
        G = lb.shape[-1]
        detected = sensing[0].expand(*batch, m).reshape(n, m).to(torch.bool).contiguous()
        detection = sensing[1].expand(*batch, G, G).reshape(n, G, G)
        detection = detection.to(torch.float32).contiguous()
    belief_cpu.measure(
        lb,
        robots,
        config.centers,
        zs,
        new,
        cells,
        img,
        config.noise_std,
        *kinds,
        stats=stats,
        detected=detected,
        detection=detection,
        centroid=centroid,
    )
    if centroid is not None:
        est = _cell_centres(
            centroid[..., 0], centroid[..., 1], config.area_size / lb.shape[-1], lb.dtype
        )
    else:
        est = estimate(new, config.area_size, config.estimator)
    return _batch_shaped(new, est, img, log_belief.shape, batch)


def _kernel_kinds(sensor: SensorModel) -> tuple[int, bool] | None:
    """The C++ kernel's (field kind, periodic residual) for ``sensor``, or None if it has none.

    Read from the methods the sensor class uses, not its name: the bearing's fused field and
    wrapped residual (1, True), the range's field with the base class's residual (2, False).
    A sensor that overrides either gets None (and the torch kernels).
    """
    from activeloc.sensors import BearingSensor, RangeSensor

    cls = type(sensor)
    if (cls.fused_field, cls.squared_residual) == (
        BearingSensor.fused_field,
        BearingSensor.squared_residual,
    ):
        return 1, True
    if (cls.field, cls.fused_field, cls.squared_residual) == (
        RangeSensor.field,
        SensorModel.fused_field,
        SensorModel.squared_residual,
    ):
        return 2, False
    return None
