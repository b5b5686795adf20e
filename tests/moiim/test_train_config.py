import pytest

from moiim.config import PRESETS, TrainConfig, preset_config


def test_presets_hold_the_papers_values():
    for name in ("paper-c3", "paper-c4"):
        cfg = PRESETS[name]
        assert (cfg.mutation_prob, cfg.mutation_fraction) == (0.3, 0.15)
        assert (cfg.mu_learning_rate, cfg.mu_entropy, cfg.es.k) == (1e-5, 0.01, 10)
        assert cfg.total_frames == 1_500_000
    assert PRESETS["paper-c3"].env_config().coupling == 3 and PRESETS["paper-c4"].env_config().coupling == 4
    assert PRESETS["paper-c4"].env_config().n_agents == 18


def test_every_rung_has_a_paper_a_shared_and_a_tuned_preset_that_differ_in_their_choices_only():
    from mining_env.config import PRESETS as ENV_PRESETS
    from mining_env.config import rung_of
    from moiim.ddpg import DDPGConfig

    assert set(PRESETS) == {f"{kind}-{env}" for kind in ("paper", "shared", "tuned") for env in ENV_PRESETS} | {"demo"}
    for c in ENV_PRESETS:
        paper, shared, tuned = PRESETS[f"paper-{c}"], PRESETS[f"shared-{c}"], PRESETS[f"tuned-{c}"]
        assert paper == TrainConfig(env_preset=c, total_frames=1_500_000)
        assert shared == paper.replace(shared_class_policy=True, crossover="team", init_scale=10.0)
        assert (paper.shared_class_policy, paper.crossover, paper.init_scale) == (False, "policy", 1.0)
        base = paper if rung_of(c) == "c1" else shared.replace(init_scale=3.0)
        assert tuned == base.replace(immigrants=5, progress_bonus=0.01, ddpg=DDPGConfig(action_l2=1.0))


def test_learner_fields_leave_out_how_a_run_is_run_and_keep_what_it_learns():
    base = preset_config("tuned-c3")
    run = base.replace(seed=4, device="cuda", total_frames=10, checkpoint_every=3, checkpoint_minutes=1.0)
    assert run.learner_fields() == base.learner_fields()
    assert "seed" not in base.learner_fields() and base.learner_fields()["ddpg"]["action_l2"] == 1.0
    assert base.replace(immigrants=0).learner_fields() != base.learner_fields()


def test_round_trip_through_json_keeps_tuple_overrides_equal():
    import json

    cfg = TrainConfig(env_overrides=(("composition", (5, 5, 6)), ("iron_radius_range", [9, 11])))
    assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_round_trip_through_a_dict():
    cfg = preset_config("paper-c3", seed=4, env_overrides=(("presence_only", True),))
    again = TrainConfig.from_dict(cfg.to_dict())
    assert again == cfg and again.env_config().presence_only and again.env_config().layout_seed == 4


@pytest.mark.parametrize("field, value, words", [
    ("population_size", 0, "population_size=0"),
    ("n_elites", 0, "n_elites=0"),
    ("init_scale", 0.0, "init_scale=0.0"),
    ("initial_pool_size", -1, "initial_pool_size=-1"),
    ("n_elites", 20, "n_elites=20"),
    ("mutation_prob", 1.5, "mutation_prob=1.5"),
    ("sampling", "greedy", "sampling='greedy'"),
    ("target_tradeoff", (0.5,), "target_tradeoff"),
    ("env_preset", "c5", "env_preset='c5'"),
    ("es", {"sigma": 0.1}, "es="),
    ("shared_class_policy", 1, "shared_class_policy=1"),
    ("crossover", "uniform", "crossover='uniform'"),
    ("progress_bonus", -0.01, "progress_bonus=-0.01"),
    ("progress_bonus", float("nan"), "progress_bonus=nan"),
    ("immigrants", -1, "immigrants=-1"),
    ("composition", "learned", "composition='learned'.*'sampled', 'preset'"),
    ("immigrants", 16, "immigrants=16.*population_size - n_elites = 15"),
])
def test_bad_values_name_the_field(field, value, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        TrainConfig(**{field: value})


def test_nested_configs_round_trip_and_validate():
    from moiim.novelty_es import ESConfig

    cfg = TrainConfig(es=ESConfig(population=6, update="ranked"))
    assert TrainConfig.from_dict(cfg.to_dict()).es == cfg.es
    with pytest.raises(ValueError, match="ESConfig.sigma=0.0"):
        TrainConfig.from_dict({**cfg.to_dict(), "es": {**cfg.to_dict()["es"], "sigma": 0.0}})


def test_bad_env_override_names_the_env_field():
    with pytest.raises(ValueError, match="coupling"):
        TrainConfig(env_overrides=(("coupling", 0),))
    with pytest.raises(ValueError, match="env_overrides='speed'"):
        TrainConfig(env_overrides=(("speed", 2),))
    with pytest.raises(ValueError, match="env_overrides='randomize_layout'.*fixed layout"):
        TrainConfig(env_overrides=(("randomize_layout", True),))
