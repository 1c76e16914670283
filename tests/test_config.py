"""Typed configs from params blocks: validation names the key and what is allowed."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from lla_tasks.config import apply_overrides, from_mapping, load_params, to_mapping
from lla_tasks.errors import ConfigError


@dataclass(frozen=True)
class Inner:
    gain: float = 0.5
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not 0 <= self.gain <= 1:
            raise ValueError("`gain` must be in the range [0, 1]")


@dataclass(frozen=True)
class Outer:
    seed: int = 0
    inner: Inner = field(default_factory=Inner)
    span: tuple[float, float] = (1.0, 2.0)


def test_nested_mapping_builds_typed_config() -> None:
    """A nested mapping becomes nested frozen dataclasses with converted types."""
    cfg = from_mapping(Outer, {"seed": 3, "inner": {"gain": 1, "names": ["a", "b"]},
                               "span": [0, 5]})
    assert cfg == Outer(3, Inner(1.0, ("a", "b")), (0.0, 5.0))
    assert isinstance(cfg.inner.gain, float)


def test_unknown_key_is_named() -> None:
    """A typo in params fails with the bad key and the allowed ones."""
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['sed'\].*allowed"):
        from_mapping(Outer, {"sed": 1})


def test_range_check_message_reaches_user() -> None:
    """``__post_init__`` range checks surface as ConfigError naming the field path."""
    with pytest.raises(ConfigError, match=r"Outer.inner: `gain` must be in the range \[0, 1\]"):
        from_mapping(Outer, {"inner": {"gain": 2.0}})


def test_wrong_type_is_rejected() -> None:
    """A string where an integer belongs is an error, not a silent cast."""
    with pytest.raises(ConfigError, match="expected an integer"):
        from_mapping(Outer, {"seed": "3"})


def test_overrides_parse_yaml_values(tmp_path) -> None:
    """``--set a.b=value`` parses the value as YAML and refuses unknown keys."""
    p = tmp_path / "params.yaml"
    p.write_text("ingest:\n  bvh:\n    enabled: false\n    paths: []\n")
    params = load_params(p, ["ingest.bvh.enabled=true", "ingest.bvh.paths=[a, b]"])
    assert params["ingest"]["bvh"] == {"enabled": True, "paths": ["a", "b"]}
    with pytest.raises(ConfigError, match="unknown key"):
        apply_overrides(params, ["ingest.bvh.enabld=true"])


def test_to_mapping_round_trips() -> None:
    """A config written as plain YAML data rebuilds the same config."""
    cfg = Outer(7, Inner(0.25, ("x",)), (0.5, 1.5))
    assert from_mapping(Outer, to_mapping(cfg)) == cfg


def test_repository_params_validate() -> None:
    """The repository's params.yaml ingest block builds a valid IngestConfig."""
    from pathlib import Path

    from lla_tasks.stages.ingest import IngestConfig

    params = load_params(Path(__file__).resolve().parents[1] / "params.yaml")
    cfg = from_mapping(IngestConfig, params["ingest"], "ingest")
    assert cfg.synthetic.enabled and not cfg.bvh.enabled
