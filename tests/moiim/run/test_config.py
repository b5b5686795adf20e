"""moiim.run.config: the fields every run has, validated at construction, through config.json and back."""

import json
from dataclasses import dataclass

import pytest

from moiim.run.config import RunConfig, check_number, field_docs


@dataclass(frozen=True)
class Inner:
    width: int = 4
    """A nested config's field."""


@dataclass(frozen=True)
class ToyConfig(RunConfig):
    """A learner's config as the learners write theirs."""

    NESTED_CONFIGS = {"inner": Inner}
    rate: float = 0.5
    """A number of the learner's."""
    pair: tuple[float, float] = (1.0, 2.0)
    """A tuple, a list in JSON."""
    inner: Inner = Inner()
    """A nested config."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_number(type(self).__name__, "rate", self.rate, 0.0)


def test_a_config_round_trips_through_json_with_its_tuples_and_nested_configs():
    config = ToyConfig(env_preset="c1-wholemap", env_overrides=(("composition", [2, 2, 2]),), seed=3,
                       pair=(0.5, 0.25), inner=Inner(width=8))
    assert config.env_overrides == (("composition", (2, 2, 2)),)  # normalised as MiningConfig holds it
    again = ToyConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config and again.inner == Inner(width=8) and again.pair == (0.5, 0.25)
    assert config.env_config().layout_seed == 3 and config.env_config().obs_radius_range == (150.0, 150.0)


def test_learner_fields_and_resume_ignore_only_how_a_run_is_run():
    config = ToyConfig(seed=1)
    steered = config.replace(seed=7, device="cuda", total_frames=10, checkpoint_every=2, checkpoint_minutes=0.0)
    assert steered.learner_fields() == config.learner_fields()
    assert config.resumable_as(config.replace(total_frames=10, checkpoint_every=3))
    assert not config.resumable_as(config.replace(seed=2)) and not config.resumable_as(config.replace(rate=0.1))
    assert not RunConfig().resumable_as(ToyConfig())  # a run of another learner's config


@pytest.mark.parametrize("changes, message", [
    ({"env_preset": "c9"}, "ToyConfig.env_preset='c9' is invalid: expected one of"),
    ({"env_overrides": (("layout_seed", 1),)}, "a run plays one fixed layout, drawn from its seed"),
    ({"env_overrides": (("no_such", 1),)}, "expected MiningConfig fields"),
    ({"env_overrides": (("coupling", 0),)}, "MiningConfig.coupling=0 is invalid"),
    ({"seed": -1}, "ToyConfig.seed=-1 is invalid: expected an integer >= 0"),
    ({"total_frames": 1.5}, "ToyConfig.total_frames=1.5 is invalid"),
    ({"checkpoint_minutes": float("inf")}, "checkpoint_minutes=inf is invalid: expected a finite number >= 0"),
    ({"device": ""}, "ToyConfig.device='' is invalid"),
    ({"inner": {"width": 8}}, "ToyConfig.inner={'width': 8} is invalid: expected a Inner"),
    ({"rate": 0.0}, "ToyConfig.rate=0.0 is invalid: expected a finite number > 0")])
def test_a_bad_value_names_the_config_the_field_and_what_is_allowed(changes, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        ToyConfig(**changes)
    with pytest.raises(ValueError, match="ToyConfig has no field"):
        ToyConfig.from_dict({"no_such": 1})


def test_field_docs_read_every_fields_docstring_up_the_bases():
    docs = field_docs(ToyConfig)
    assert docs["rate"] == "A number of the learner's." and docs["seed"].startswith("Seeds the layout")
