"""The unified human–humanoid motion vocabulary (paper section 3.1).

- :mod:`~lla_tasks.tokenizer.config`: :class:`TokenizerConfig` (the ``tokenizer`` params block).
- :mod:`~lla_tasks.tokenizer.model`: dual-branch VQ-VAE with an implicitly partitioned quantiser.
- :mod:`~lla_tasks.tokenizer.data`: paired clips, normalisation, mirroring, window sampling.
- :mod:`~lla_tasks.tokenizer.train`: the training loop (checkpoints, resume, loss curve).
- :mod:`~lla_tasks.tokenizer.tokens`: :class:`Tokenizer`, ids ↔ ``<cb{i}_{j}>`` text, export.
- :mod:`~lla_tasks.tokenizer.decode`: tokens → human joints, tokens → robot features → qpos.
- :mod:`~lla_tasks.tokenizer.metrics`, :mod:`~lla_tasks.tokenizer.report`,
  :mod:`~lla_tasks.tokenizer.bench`.

Torch is imported only by the modules that need it; ``import lla_tasks.tokenizer`` is cheap.
"""

from lla_tasks.tokenizer.config import TokenizerConfig

__all__ = ["TokenizerConfig"]
