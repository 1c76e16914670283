"""A trained student as a controller, and the timing of tokens against control steps.

Token timing: one token position covers ``downsample`` feature frames at 20 fps
(``4 / 20 = 0.2 s``), i.e. ``steps_per_token = 0.2 s / control_dt`` control steps (10 at
50 Hz). At control step t the policy acts towards step t + 1, so the current token position
is ``min((t + 1) // steps_per_token, S − 1)`` and the phase within it
``((t + 1) mod steps_per_token) / steps_per_token``.

``policy.pt`` (written by :func:`save_policy`) holds the weights (the frozen codebook vectors
included, so that execution needs no tokenizer), the architecture, the observation layout,
the token timing and the teacher's simulator config the student was trained in.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lla_tasks.config import from_mapping, to_mapping
from lla_tasks.control.student.config import CvaeConfig
from lla_tasks.control.student.model import StudentCVAE
from lla_tasks.io.atomic import atomic_path
from lla_tasks.sim.config import SimConfig

__all__ = ["steps_per_token", "token_at", "token_window", "window_ids", "StudentPolicy",
           "StudentController", "save_policy", "load_student", "POLICY_FILE"]

POLICY_FILE = "policy.pt"


def steps_per_token(token_seconds: float, control_dt: float) -> int:
    """Control steps per token position (``0.2 s / 0.02 s = 10``).

    Raises:
        ValueError: the token duration is not a whole number of control steps.
    """
    k = token_seconds / control_dt
    if k < 1 or abs(k - round(k)) > 1e-6:
        raise ValueError(f"a token lasts {token_seconds} s, not a whole number of "
                         f"{control_dt} s control steps")
    return int(round(k))


def token_at(step: np.ndarray, spt: int, num_tokens: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Token position ``(N,)`` and phase ``(N,)`` of control steps ``step`` (acting to step+1).

    Past the last position the last token is held (phase keeps cycling).
    """
    target = np.asarray(step, np.int64) + 1
    pos = np.minimum(target // spt, np.asarray(num_tokens, np.int64) - 1)
    return pos, (target % spt) / float(spt)


def token_window(seq: np.ndarray, pos: np.ndarray, lookahead: int) -> np.ndarray:
    """Ids ``(B, (1 + lookahead)·N)`` of positions ``pos … pos + lookahead`` of ``seq``.

    Args:
        seq: ``(S, N)`` token ids of one sequence.
        pos: ``(B,)`` current positions (``0 … S − 1``).
        lookahead: Positions after the current one; past the end the last one is held.
    """
    seq = np.asarray(seq)
    idx = np.minimum(np.asarray(pos, np.int64)[:, None] + np.arange(lookahead + 1), len(seq) - 1)
    return seq[idx].reshape(len(idx), -1)


def window_ids(seqs: Sequence[np.ndarray], frame: np.ndarray, spt: int, lookahead: int
               ) -> tuple[np.ndarray, np.ndarray]:
    """Ids ``(B, (1 + lookahead)·N)`` and phase ``(B,)`` of B environments, environment b at
    control step ``frame[b]`` of its own sequence ``seqs[b]`` ``(S_b, N)``
    (:func:`token_at`, then :func:`token_window`)."""
    pos, phase = token_at(frame, spt, np.array([len(t) for t in seqs]))
    return np.concatenate([token_window(t, np.array([p]), lookahead)
                           for t, p in zip(seqs, pos, strict=True)]), phase


class StudentPolicy:
    """A trained student: ``act(prop, ids, phase, goal=None) → (N, nj)`` normalised actions.

    Attributes:
        sim_config: The teacher's simulator config (what the student was trained in).
        steps_per_token: Control steps per token position.
        prop_dim: Width of s_t.
    """

    def __init__(self, state: dict, device: str = "cpu") -> None:
        self.device = device
        self.meta = {k: v for k, v in state.items() if k != "model"}
        self.cvae_cfg = from_mapping(CvaeConfig, state["cvae"], "cvae")
        self.sim_config: SimConfig = from_mapping(SimConfig, state["sim_config"], "sim_config")
        self.prop_dim = int(state["prop_dim"])
        self.num_joints = int(state["num_joints"])
        self.steps_per_token = int(state["steps_per_token"])
        self.num_codebooks = int(state["num_codebooks"])
        self.codebook_size = int(state["codebook_size"])
        self.lookahead = self.cvae_cfg.lookahead_tokens
        start = state.get("start_qpos")
        self.start_qpos: np.ndarray | None = (None if start is None
                                              else np.asarray(start, np.float64))
        """``(nq,)`` the run-time start pose (``None``: the nominal pose)."""
        codebooks = state["model"].get("codebooks")
        self.model = StudentCVAE(self.cvae_cfg, self.prop_dim, self.num_joints,
                                 int(state["num_actions"]), codebooks, self.num_codebooks,
                                 self.codebook_size)
        self.model.load_state_dict(state["model"])
        self.model.to(device).eval()

    @torch.no_grad()
    def act(self, prop: np.ndarray, ids: np.ndarray, phase: np.ndarray,
            goal: np.ndarray | None = None) -> np.ndarray:
        """Actions ``(N, nj)`` float64 for ``prop`` ``(N, 6 + 3 nj)``, ``ids``
        ``(N, (1 + lookahead)·N_cb)`` (:func:`token_window`),
        ``phase`` ``(N,)``; ``goal`` ``(N, 2 nj + 9)`` only for the unmasked mode."""
        t = lambda x: torch.as_tensor(np.asarray(x, np.float32), device=self.device)  # noqa: E731
        ids_t = torch.as_tensor(np.asarray(ids, np.int64), device=self.device)
        out = self.model.act(t(prop), ids_t, t(phase), None if goal is None else t(goal))
        return out.cpu().numpy().astype(np.float64)


class StudentController:
    """The student inside :func:`lla_tasks.sim.rollout.rollout_clips` (evaluation).

    Args:
        policy: The student.
        tokens: Token ids ``(S_c, N)`` per clip id. Looked up through the id of the clip each
            environment tracks (``env.lib.clip_ids``), so any batching or repetition of the
            clips by ``rollout_clips`` (batches of 16, several episodes per clip) gets each
            clip's own tokens.
        mode: ``tokens``: only s_t (the first ``prop_dim`` columns of the policy observation)
            and the tokens reach the network — the goal columns are never read;
            ``unmasked``: g_track too.
    """

    def __init__(self, policy: StudentPolicy, tokens: Mapping[str, np.ndarray],
                 mode: str = "tokens") -> None:
        if mode not in ("tokens", "unmasked"):
            raise ValueError("`mode` must be 'tokens' or 'unmasked'")
        self.policy, self.mode = policy, mode
        self.tokens = {c: np.asarray(t, np.int64) for c, t in tokens.items()}
        self.name = f"student ({'tokens only' if mode == 'tokens' else 'g_track unmasked'})"

    def ids(self, clip_ids: Sequence[str], frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ids ``(N, (1 + lookahead)·N_cb)`` and phase ``(N,)`` of environments tracking
        ``clip_ids`` at ``frame``.

        Raises:
            KeyError: a clip has no tokens.
        """
        seqs = []
        for c in clip_ids:
            if c not in self.tokens:
                raise KeyError(f"no tokens for clip {c!r}")
            seqs.append(self.tokens[c])
        return window_ids(seqs, frame, self.policy.steps_per_token, self.policy.lookahead)

    def __call__(self, obs: dict[str, np.ndarray], env: Any) -> np.ndarray:
        p = self.policy.prop_dim
        ids, phase = self.ids([env.lib.clip_ids[c] for c in env.clip], env.frame)
        goal = obs["policy"][:, p:] if self.mode == "unmasked" else None
        return self.policy.act(obs["policy"][:, :p], ids, phase, goal)


def save_policy(path: str | Path, model: StudentCVAE, meta: dict) -> Path:
    """Write ``policy.pt`` atomically: weights + ``meta`` (architecture, layout, timing)."""
    state = {"model": model.state_dict(), "cvae": to_mapping(model.cfg), **meta}
    with atomic_path(Path(path)) as tmp:
        torch.save(state, tmp)
    return Path(path)


def load_student(path: str | Path, device: str = "cpu") -> StudentPolicy:
    """Load ``policy.pt`` (or a DAgger checkpoint, which carries the same metadata)."""
    state = torch.load(Path(path), map_location=device, weights_only=False)
    if "policy" in state:  # a checkpoint
        state = state["policy"]
    return StudentPolicy(state, device)
