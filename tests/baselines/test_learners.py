"""baselines.learners, the registry: every learner named once, with its config on every environment preset."""

import pytest

from baselines.evolution import NSGA2Config
from baselines.learners import ALGORITHMS, LEARNERS, config_class, learner_spec
from mining_env.config import PRESETS as ENV_PRESETS
from moiim.config import PRESETS, TrainConfig
from moiim.train import MOIIM


def test_moiim_learners_are_one_learner_class_under_the_paper_and_tuned_presets():
    assert {name for name, spec in LEARNERS.items() if spec.learner is MOIIM} == {
        "moiim", "moiim-uniform", "moiim-uniform-pf", "moiim-chebyshev", "moiim-tuned"}
    for env_preset in ENV_PRESETS:
        assert LEARNERS["moiim"].preset(env_preset) == PRESETS[f"paper-{env_preset}"]
        assert LEARNERS["moiim-tuned"].preset(env_preset) == PRESETS[f"tuned-{env_preset}"]
        assert LEARNERS["moiim-chebyshev"].preset(env_preset) == \
            PRESETS[f"paper-{env_preset}"].replace(sampling="chebyshev")
    assert ALGORITHMS == ("moiim", "nsga2", "spea2", "moaim", "mrl", "ippo", "mappo", "random-search")
    assert config_class("moiim") is TrainConfig and config_class("nsga2") is NSGA2Config


def test_unknown_names_are_clear_errors():
    with pytest.raises(ValueError, match="learner='ppo' is unknown; expected one of moiim, moiim-uniform"):
        learner_spec("ppo")
    with pytest.raises(ValueError, match="algorithm='ppo' is unknown; expected one of moiim, nsga2"):
        config_class("ppo")
    with pytest.raises(ValueError, match="preset='c5' is unknown"):
        LEARNERS["mrl"].preset("c5")


@pytest.mark.parametrize("name, entropy_coef", [("ippo-curriculum-entropy0", 0.0),
                                                 ("ippo-curriculum-entropy1e-4", 1e-4)])
def test_the_curricula_start_from_ippo_on_c1_and_differ_in_the_entropy_bonus_alone(name, entropy_coef):
    plain, variant = LEARNERS["ippo-curriculum"], LEARNERS[name]
    assert plain.starts_from == variant.starts_from == {"c2": ("ippo", "c1"), "c3": ("ippo", "c1"),
                                                        "c4": ("ippo", "c1")}
    for env_preset in ENV_PRESETS:
        assert variant.preset(env_preset) == plain.preset(env_preset).replace(entropy_coef=entropy_coef)
        assert plain.preset(env_preset) == LEARNERS["ippo"].preset(env_preset)


def test_the_ladder_climbs_a_rung_at_a_time_with_the_bonus_of_the_1e_4_curriculum():
    ladder = LEARNERS["ippo-ladder-entropy1e-4"]
    assert ladder.starts_from == {"c2": ("ippo", "c1"), "c3": ("ippo-ladder-entropy1e-4", "c2"),
                                  "c4": ("ippo-ladder-entropy1e-4", "c3")}
    for env_preset in ENV_PRESETS:
        assert ladder.preset(env_preset) == LEARNERS["ippo-curriculum-entropy1e-4"].preset(env_preset)
