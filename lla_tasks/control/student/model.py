"""The student CVAE (paper §3.2, after MaskedMimic / ControlVAE).

Inputs per sample (``B`` rows):

- ``prop`` ``(B, 6 + 3 nj)``: proprioception s_t (robot root frame; see
  :mod:`lla_tasks.sim.observations`);
- ``goal`` ``(B, 2 nj + 9)``: tracking goal g_track (only where the keep mask is 1);
- ``keep`` ``(B, 2 nj + 9)``: 0/1 keep mask of M (:mod:`~.masking`);
- ``ids`` ``(B, W·N)``: the N code ids of the current token position, then of the next
  ``W − 1 = cfg.lookahead_tokens`` positions (:func:`~.policy.token_window`);
- ``phase`` ``(B,)``: time within the current token, 0 … 1.

Networks (ŝ, ĝ normalised with statistics of the aggregated data)::

    g_vocab = [where(keep, ĝ, 0), keep, emb(ids_t), …, emb(ids_t+L), phase]
    prior    ρ(z | s, g_vocab) = N(μ_ρ, σ_ρ)
    encoder  E(z | s, g_track) = N(μ_ρ + μ_E, σ_E)         (residual to the prior's mean)
    decoder  D(a | s, z)       (deterministic mean action, normalised units)

Training: z = μ_ρ + μ_E + σ_E ε, loss ‖a_T − D(s, z)‖² + λ_KL·KL(E ‖ ρ)
+ λ_P·‖a_T − D(s, μ_ρ)‖² (the last term, ``cvae.prior_imitation_weight``, trains the run-time
action directly). Acting: tokens only, z = μ_ρ; with the goal unmasked, z = μ_ρ + μ_E (the
posterior mean).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lla_tasks.control.student.config import CvaeConfig

__all__ = ["StudentCVAE", "gaussian_kl", "mlp"]

_ACT = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh}


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, activation: str) -> nn.Sequential:
    """Linear layers with ``activation`` between them (none after the last)."""
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), _ACT[activation]()]
        in_dim = h
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


def gaussian_kl(mu_q: Tensor, log_std_q: Tensor, mu_p: Tensor, log_std_p: Tensor) -> Tensor:
    """KL(N(μ_q, σ_q²) ‖ N(μ_p, σ_p²)) of diagonal Gaussians, summed over the last axis.

    ``Σ log σ_p/σ_q + (σ_q² + (μ_q − μ_p)²) / (2 σ_p²) − ½`` → shape ``(...)``.
    """
    var_q, var_p = torch.exp(2 * log_std_q), torch.exp(2 * log_std_p)
    kl = log_std_p - log_std_q + (var_q + (mu_q - mu_p) ** 2) / (2 * var_p) - 0.5
    return kl.sum(-1)


class StudentCVAE(nn.Module):
    """Prior, residual encoder and decoder (see the module docstring).

    Args:
        cfg: Architecture.
        prop_dim: Width of s_t.
        num_joints: nj (g_track is ``2 nj + 9`` wide).
        num_actions: Action width (nj).
        codebooks: ``(N, K, d)`` frozen tokenizer code vectors (``cfg.token_embedding ==
            "codebook"``), else ``None``.
        num_codebooks, codebook_size: N and K (for the ``learned`` embedding and checks).
    """

    def __init__(self, cfg: CvaeConfig, prop_dim: int, num_joints: int, num_actions: int,
                 codebooks: Tensor | None, num_codebooks: int, codebook_size: int) -> None:
        super().__init__()
        self.cfg, self.num_joints = cfg, num_joints
        self.num_codebooks, self.codebook_size = num_codebooks, codebook_size
        self.window = 1 + cfg.lookahead_tokens
        goal_dim = 2 * num_joints + 9
        if cfg.token_embedding == "codebook":
            if codebooks is None or tuple(codebooks.shape[:2]) != (num_codebooks, codebook_size):
                raise ValueError(f"the codebook embedding needs ({num_codebooks}, "
                                 f"{codebook_size}, d) code vectors")
            self.register_buffer("codebooks", codebooks.detach().float().clone())
            tok_dim = num_codebooks * int(codebooks.shape[2])
            self.embedding = None
        else:
            self.codebooks = None
            self.embedding = nn.Embedding(num_codebooks * codebook_size, cfg.learned_embedding_dim)
            tok_dim = num_codebooks * cfg.learned_embedding_dim
        self.vocab_dim = 2 * goal_dim + self.window * tok_dim + int(cfg.phase)
        h, z = cfg, cfg.latent_dim
        self.prior = mlp(prop_dim + self.vocab_dim, h.prior_hidden, 2 * z, h.activation)
        self.encoder = mlp(prop_dim + goal_dim, h.encoder_hidden, 2 * z, h.activation)
        self.decoder = mlp(prop_dim + z, h.decoder_hidden, num_actions, h.activation)
        for name, dim in (("prop", prop_dim), ("goal", goal_dim)):
            self.register_buffer(f"{name}_mean", torch.zeros(dim))
            self.register_buffer(f"{name}_std", torch.ones(dim))

    # ------------------------------------------------------------------ pieces
    def set_normalizer(self, prop: Tensor, goal: Tensor, floor: float = 1e-2) -> None:
        """Fit the input statistics on ``(M, ·)`` samples (std floored at ``floor``)."""
        self.prop_mean.copy_(prop.mean(0))
        self.prop_std.copy_(prop.std(0).clamp_min(floor))
        self.goal_mean.copy_(goal.mean(0))
        self.goal_std.copy_(goal.std(0).clamp_min(floor))

    def embed_tokens(self, ids: Tensor) -> Tensor:
        """``(B, W·N)`` code ids (W token positions of N codes) → ``(B, W·tok_dim)``."""
        ids = ids.long()
        n, w = self.num_codebooks, self.window
        if ids.ndim != 2 or ids.shape[1] != w * n:
            raise ValueError(f"token ids must have shape (B, {w * n}) ({w} positions x {n} "
                             f"codes), got {tuple(ids.shape)}")
        if int(ids.min()) < 0 or int(ids.max()) >= self.codebook_size:
            raise ValueError(f"token ids must be in [0, {self.codebook_size})")
        if self.codebooks is not None:
            parts = [self.codebooks[j % n, ids[:, j]] for j in range(w * n)]
            return torch.cat(parts, dim=-1)
        offset = (torch.arange(w * n, device=ids.device) % n) * self.codebook_size
        return self.embedding(ids + offset).flatten(1)

    def _split(self, out: Tensor) -> tuple[Tensor, Tensor]:
        mu, log_std = out.chunk(2, dim=-1)
        return mu, log_std.clamp(self.cfg.min_log_std, self.cfg.max_log_std)

    def normalise(self, prop: Tensor, goal: Tensor | None) -> tuple[Tensor, Tensor | None]:
        s = (prop - self.prop_mean) / self.prop_std
        g = None if goal is None else (goal - self.goal_mean) / self.goal_std
        return s, g

    def g_vocab(self, g_norm: Tensor | None, keep: Tensor, ids: Tensor, phase: Tensor) -> Tensor:
        """``[M(ĝ), keep, emb(ids), phase]``; a masked goal value is never read (even NaN)."""
        masked = (torch.zeros_like(keep) if g_norm is None
                  else torch.where(keep > 0, g_norm, torch.zeros_like(g_norm)))
        parts = [masked, keep, self.embed_tokens(ids)]
        if self.cfg.phase:
            parts.append(phase.reshape(-1, 1).to(keep.dtype))
        return torch.cat(parts, dim=-1)

    def prior_dist(self, s: Tensor, g_vocab: Tensor) -> tuple[Tensor, Tensor]:
        """Normalised s, g_vocab → prior (μ_ρ, log σ_ρ), each ``(B, z)``."""
        return self._split(self.prior(torch.cat([s, g_vocab], -1)))

    def encoder_dist(self, s: Tensor, g_norm: Tensor) -> tuple[Tensor, Tensor]:
        """Normalised s, g_track → residual (μ_E, log σ_E), each ``(B, z)``."""
        return self._split(self.encoder(torch.cat([s, g_norm], -1)))

    # ------------------------------------------------------------------ use
    def forward(self, prop: Tensor, goal: Tensor, keep: Tensor, ids: Tensor, phase: Tensor,
                noise: Tensor | None = None) -> dict[str, Tensor]:
        """The training path: actions decoded from the encoder's sample, and the KL.

        Returns ``action`` ``(B, nj)``, ``action_prior`` ``(B, nj)`` (decoded from the prior's
        mean, the acting path), ``kl`` ``(B,)`` and the four distribution parameters.
        ``noise`` ``(B, z)``: the ε of the reparametrisation (drawn when ``None``).
        """
        s, g = self.normalise(prop, goal)
        mu_p, ls_p = self.prior_dist(s, self.g_vocab(g, keep, ids, phase))
        mu_r, ls_e = self.encoder_dist(s, g)
        mu_e = mu_p + mu_r
        eps = torch.randn_like(mu_e) if noise is None else noise
        z = mu_e + torch.exp(ls_e) * eps
        return {"action": self.decoder(torch.cat([s, z], -1)),
                "action_prior": self.decoder(torch.cat([s, mu_p], -1)),
                "kl": gaussian_kl(mu_e, ls_e, mu_p, ls_p),
                "mu_prior": mu_p, "log_std_prior": ls_p, "mu_enc": mu_e, "log_std_enc": ls_e}

    @torch.no_grad()
    def act(self, prop: Tensor, ids: Tensor, phase: Tensor, goal: Tensor | None = None
            ) -> Tensor:
        """Deterministic action ``(B, nj)``.

        ``goal is None``: tokens only (everything masked), z = μ_ρ. Otherwise the goal is
        unmasked and z = μ_ρ + μ_E.
        """
        b = prop.shape[0]
        keep = torch.zeros(b, 2 * self.num_joints + 9, device=prop.device)
        s, g = self.normalise(prop, goal)
        if g is not None:
            keep = torch.ones_like(keep)
        mu_p, _ = self.prior_dist(s, self.g_vocab(g, keep, ids, phase))
        z = mu_p if g is None else mu_p + self.encoder_dist(s, g)[0]
        return self.decoder(torch.cat([s, z], -1))
