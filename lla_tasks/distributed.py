"""Data-parallel training under ``torchrun``: the machinery every trainer shares.

Launch (CPU: gloo; CUDA: nccl, one GPU per process)::

    torchrun --standalone --nproc_per_node=2 -m lla_tasks.cli tokenizer
    lla tokenizer --nproc 2          # the same: re-executes itself under torch.distributed.run

``torchrun`` sets ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``, ``MASTER_ADDR`` and ``MASTER_PORT``;
:func:`session` reads them. Without them (plain ``lla tokenizer``) it yields a one-process
:class:`DistContext` and every helper here is a no-op, so one code path serves both.

What a trainer built on this module promises, with W processes:

- **Same global batch.** ``batch_size`` is the *global* batch whatever W (it must divide by
  W). Every rank draws the whole global batch from the same seeded generator (seeds come from
  params) and keeps its contiguous shard (:meth:`DistContext.shard`), so the union of the
  shards is exactly the batch one process would draw at that step.
- **Same gradient.** Losses are normalised by *global* counts (:meth:`DistContext.all_sum` of
  the per-shard frame/token counts) and gradients are averaged over ranks (DDP or
  :func:`average_gradients`), so a step's gradient equals the one-process gradient of the same
  batch up to floating-point summation order (~1e-6 relative).
- **Parameters in sync.** Ranks start from the same weights (same seed, then a broadcast from
  rank 0) and apply the same averaged gradient with the same optimiser, so they stay equal
  (:func:`params_digest` checks it bit for bit).
- **Rank 0 writes.** Checkpoints, reports, exported tokens and final models are written by
  rank 0 alone (:attr:`DistContext.is_main`); other ranks train and return.
- **Not identical to one process:** floating-point rounding (reduction order, kernels on
  smaller shards), hence trajectories that drift apart slowly over many steps; anything drawn
  from torch's RNG on a rank's own shard (the tokenizer's k-means initialisation and dead-code
  replacement sample vectors per rank: synchronised across ranks, but not the draws one
  process makes); wall time and memory per process.
"""

from __future__ import annotations

import atexit
import contextlib
import datetime
import hashlib
import logging
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import torch
import torch.distributed as tdist

__all__ = [
    "DistContext",
    "env_world_size",
    "resolve_device",
    "session",
    "average_gradients",
    "broadcast_module",
    "params_digest",
    "wrap_ddp",
]

log = logging.getLogger(__name__)

TIMEOUT = datetime.timedelta(minutes=60)
"""Collective timeout: rank 0 evaluates and writes while the others wait at the next
collective (the default 30 min can be short for paper-scale evaluation)."""


def env_world_size() -> int:
    """``WORLD_SIZE`` from the environment (1 when not launched by torchrun)."""
    return int(os.environ.get("WORLD_SIZE", "1"))


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """``cpu``, ``cuda`` or ``auto`` (CUDA when available) → this process's device.

    Under torchrun each process gets ``cuda:<LOCAL_RANK>``.
    """
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and ":" not in name:
        return torch.device("cuda", local_rank)
    return torch.device(name)


@dataclass(frozen=True)
class DistContext:
    """Who this process is in the data-parallel group, and where it computes."""

    rank: int = 0
    """Global rank, 0 … W−1 (0 = the one that writes)."""
    world_size: int = 1
    """W, the number of processes."""
    local_rank: int = 0
    """Rank on this machine (selects the GPU)."""
    device: torch.device = torch.device("cpu")
    """This process's device."""
    backend: str | None = None
    """``gloo`` (CPU), ``nccl`` (CUDA), or None for one process."""

    @property
    def distributed(self) -> bool:
        """Whether there is a process group with more than one process."""
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the only process that writes files."""
        return self.rank == 0

    def shard(self, n: int, what: str = "batch_size", even: bool = True) -> slice:
        """This rank's contiguous rows of a global batch of ``n`` rows.

        Args:
            n: Rows of the global batch.
            what: Its name, for the error message.
            even: Require equal shards (``n`` divisible by W); else near-equal shards
                (rows ``n·r // W`` to ``n·(r+1) // W``), for batches such as the last one of
                an epoch. Either way the union of the shards, in rank order, is the batch.

        Raises:
            ValueError: ``even`` and ``n`` is not divisible by W, or a shard would be empty.
        """
        w, r = self.world_size, self.rank
        if even and n % w:
            raise ValueError(f"`{what}` {n} must be divisible by the world size {w} "
                             "(the global batch is split evenly)")
        if n < w:
            raise ValueError(f"`{what}` {n} is smaller than the world size {w}: a rank "
                             "would get no rows")
        return slice(n * r // w, n * (r + 1) // w)

    def all_sum(self, x: torch.Tensor) -> torch.Tensor:
        """Sum of ``x`` over ranks (a new tensor; ``x`` itself on one process)."""
        if not self.distributed:
            return x
        out = x.detach().clone()
        tdist.all_reduce(out, op=tdist.ReduceOp.SUM)
        return out

    def all_mean(self, x: torch.Tensor) -> torch.Tensor:
        """Mean of ``x`` over ranks."""
        return self.all_sum(x) / self.world_size if self.distributed else x

    def mean_floats(self, values: dict[str, float]) -> dict[str, float]:
        """Mean over ranks of each float metric (one all-reduce for the whole dict)."""
        if not self.distributed or not values:
            return values
        keys = sorted(values)
        vec = torch.tensor([values[k] for k in keys], dtype=torch.float64,
                           device=self.device)
        vec = self.all_mean(vec).cpu()
        return {k: float(v) for k, v in zip(keys, vec, strict=True)}

    def barrier(self) -> None:
        """Wait for every rank (no-op on one process)."""
        if self.distributed:
            if self.backend == "nccl":
                tdist.barrier(device_ids=[self.device.index or 0])
            else:
                tdist.barrier()

    def gather_objects(self, obj: object) -> list[object]:
        """Every rank's ``obj`` (picklable), in rank order."""
        if not self.distributed:
            return [obj]
        out: list[object] = [None] * self.world_size
        tdist.all_gather_object(out, obj)
        return out

    def check_same(self, value: str, what: str) -> None:
        """Raise unless every rank computed the same ``value`` (e.g. a data hash).

        Raises:
            RuntimeError: the ranks disagree (they would silently train on different data).
        """
        values = self.gather_objects(value)
        if len(set(values)) > 1:
            raise RuntimeError(f"{what} differs across ranks: {values}")


@contextlib.contextmanager
def session(device: str = "auto") -> Iterator[DistContext]:
    """The process group of this run, from torchrun's environment variables.

    When ``WORLD_SIZE`` > 1, the first session of a process initialises ``torch.distributed``
    (gloo on CPU, nccl on CUDA) and later sessions reuse it; the group is destroyed when the
    process exits (:func:`_destroy_at_exit`), because a group cannot be re-created under
    torchrun's store within one process (measured: the second ``init_process_group`` fails
    with "connection reset by peer"). Without torchrun it yields a one-process context.

    Args:
        device: ``cpu``, ``cuda`` or ``auto`` (a stage's ``device`` param).
    """
    world = env_world_size()
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    dev = resolve_device(device, local_rank)
    if world <= 1:
        yield DistContext(device=dev)
        return
    if not tdist.is_initialized():
        backend = "nccl" if dev.type == "cuda" else "gloo"
        if dev.type == "cuda":
            torch.cuda.set_device(dev)
        tdist.init_process_group(backend, timeout=TIMEOUT)
        atexit.register(_destroy_at_exit)
        log.info("rank %d/%d on %s (%s)", rank, world, dev, backend)
    ctx = DistContext(rank, world, local_rank, dev, tdist.get_backend())
    try:
        yield ctx
    except BaseException:
        log.exception("rank %d failed; the other ranks stop at their next collective", rank)
        raise
    ctx.barrier()  # every rank leaves the session together (rank 0 may still be writing)


def _destroy_at_exit() -> None:
    """Destroy the process group at interpreter exit (the cleanup torchrun expects)."""
    if tdist.is_initialized():
        tdist.destroy_process_group()


def average_gradients(params: Iterable[torch.nn.Parameter], ctx: DistContext) -> None:
    """Replace each ``.grad`` by its mean over ranks (one all-reduce of one flat buffer).

    The same mean DDP computes, for trainers whose loss does not go through one ``forward``
    (the tokenizer calls its encoders, quantiser and decoders separately, and a shard without
    paired windows leaves the robot branch without a gradient). A parameter without a
    gradient counts as zero; it keeps ``grad = None`` only when no rank has one, exactly as a
    single process on the global batch would leave it.
    """
    if not ctx.distributed:
        return
    params = [p for p in params if p.requires_grad]
    has = torch.tensor([p.grad is not None for p in params], dtype=torch.float32,
                       device=ctx.device)
    flat = torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1)
                      for p in params])
    tdist.all_reduce(flat, op=tdist.ReduceOp.SUM)
    tdist.all_reduce(has, op=tdist.ReduceOp.SUM)
    flat /= ctx.world_size
    offset = 0
    for p, h in zip(params, has.tolist(), strict=True):
        n = p.numel()
        if h > 0:
            p.grad = flat[offset:offset + n].view_as(p).clone()
        offset += n


def broadcast_module(module: torch.nn.Module, ctx: DistContext) -> None:
    """Copy rank 0's parameters and buffers onto every rank (in place)."""
    if not ctx.distributed:
        return
    with torch.no_grad():
        for t in list(module.parameters()) + list(module.buffers()):
            tdist.broadcast(t.data, src=0)


def params_digest(module: torch.nn.Module) -> str:
    """SHA-1 of every parameter's bytes, in ``named_parameters`` order (bit-exact identity)."""
    h = hashlib.sha1()
    for name, p in module.named_parameters():
        h.update(name.encode())
        h.update(p.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def wrap_ddp(model: torch.nn.Module, ctx: DistContext, **kwargs: object) -> torch.nn.Module:
    """``DistributedDataParallel(model)`` on this rank's device, or ``model`` on one process.

    DDP broadcasts rank 0's weights at construction and averages gradients in ``backward``;
    the loss must come out of ``model(...)`` (DDP's ``forward``) for that to happen.
    """
    if not ctx.distributed:
        return model
    from torch.nn.parallel import DistributedDataParallel

    ids = [ctx.device.index] if ctx.device.type == "cuda" else None
    return DistributedDataParallel(model, device_ids=ids, **kwargs)
