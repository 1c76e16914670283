"""Caption kinds and motion chain-of-thought (paper sec. 3.3): the ``annotate`` stage's library.

- :mod:`lla_tasks.annotate.classify`: atomic vs abstract/compositional captions (stated rules).
- :mod:`lla_tasks.annotate.kinematic`: the offline, deterministic CoT from joint kinematics.
- :mod:`lla_tasks.annotate.backends`: :class:`CotBackend` and the ``kinematic``,
  ``transformers`` (local VLM checkpoint) and ``openai`` (HTTP endpoint) backends.
- :mod:`lla_tasks.annotate.cot`: parsing free text into ordered steps, validation.
- :mod:`lla_tasks.annotate.prompts`: prompt templates (params ``annotate.prompts``).
- :mod:`lla_tasks.annotate.cache`: content-hash cache of backend answers.
- :mod:`lla_tasks.annotate.config`: :class:`AnnotateConfig` (params ``annotate``).

The stage is :mod:`lla_tasks.stages.annotate`. Heavy stacks (transformers, requests) load only
inside the backends that need them.
"""

from lla_tasks.annotate.classify import CaptionKind, classify_caption
from lla_tasks.annotate.config import AnnotateConfig
from lla_tasks.annotate.cot import CotLimits, CotResult, parse_cot
from lla_tasks.annotate.kinematic import KinematicConfig, kinematic_steps

__all__ = [
    "AnnotateConfig",
    "CaptionKind",
    "CotLimits",
    "CotResult",
    "KinematicConfig",
    "classify_caption",
    "kinematic_steps",
    "parse_cot",
]
