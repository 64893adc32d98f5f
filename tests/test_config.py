"""RacingConfig: Table I preset, validation, CLI generated from the fields, JSON round trip."""

import dataclasses
import json

import pytest

from regq_agent.racing.config import RacingConfig, from_dict, to_dict
from regq_agent.racing.config_cli import (
    add_config_arguments,
    build_parser,
    config_from_args,
    from_json,
    parse_config,
    to_json,
)
from regq_agent.racing.presets import PRESETS


def test_paper_preset_is_table_one():
    p = PRESETS["paper"]
    assert p.n_gd_update_critic == 12500
    assert p.n_gd_update_actor == 12500
    assert p.l_testing_episodes == 3000
    assert p.n_testing_episodes == 5
    assert p.actor_lr == 1e-4
    assert p.critic_lr == 1e-5
    assert p.supervised_lr == 1e-4
    assert p.supervised_momentum == 0.9
    assert p.soft_update == 0.1
    assert p.gamma == 0.9
    assert p.actor_hidden == (2002, 2002)
    assert p.critic_hidden == (2005, 2005)
    assert p.feature_dim == 1001
    assert p.alpha == 0.25  # Table III's best
    assert p.supervised_eps == 1e-2 and p.rho_eps == 1e-4


def test_presets_named_and_recorded():
    assert set(PRESETS) == {"paper", "cpu", "cpu_paper", "cpu_v1", "smoke", "state", "state_smoke"}
    for name, cfg in PRESETS.items():
        assert cfg.preset == name
    # cpu_paper keeps the paper's networks and constants, only counts are scaled
    cpu, paper = PRESETS["cpu_paper"], PRESETS["paper"]
    for name in ("actor_hidden", "critic_hidden", "gamma", "actor_lr", "critic_lr", "alpha"):
        assert getattr(cpu, name) == getattr(paper, name), name
    assert cpu.n_gd_update_critic < paper.n_gd_update_critic
    # cpu is cpu_paper with the labelled deviations of its RL stage, nothing else
    diff = {k for k, v in PRESETS["cpu"].to_dict().items() if v != cpu.to_dict()[k]}
    assert diff == {"preset", "alpha", "rho_form", "boundary_weight", "actor_dataset_share",
                    "actor_lr"}
    # cpu_v1 (the main job) is cpu on the benchmark's env, shorter, with the evaluation set
    diff = {k for k, v in PRESETS["cpu_v1"].to_dict().items() if v != PRESETS["cpu"].to_dict()[k]}
    assert diff == {"preset", "env_id", "epochs", "eval_episodes"}


def test_every_field_has_help():
    for f in dataclasses.fields(RacingConfig):
        assert f.metadata.get("help"), f.name


def test_json_roundtrip_all_presets():
    for cfg in PRESETS.values():
        text = to_json(cfg)
        assert json.loads(text)["actor_hidden"] == list(cfg.actor_hidden)
        assert from_json(text) == cfg
        assert from_dict(to_dict(cfg)) == cfg


def test_from_json_rejects_unknown_and_bad():
    with pytest.raises(ValueError, match="unknown RacingConfig fields"):
        from_dict({"gama": 0.9})
    with pytest.raises(ValueError, match="object"):
        from_json("[1, 2]")
    with pytest.raises(ValueError, match="gamma"):
        from_dict({"gamma": 1.5})


@pytest.mark.parametrize(
    "changes",
    [
        {"epochs": 0},
        {"batch_size": -1},
        {"actor_lr": 0.0},
        {"alpha": -0.1},
        {"actor_hidden": ()},
        {"critic_hidden": (5, 0)},
        {"feature_input_size": 8},
        {"finetune_optimizer": "rmsprop"},
        {"reward_scale": 0.0},
        {"dataset_steer_noise": -0.1},
        {"device": "tpu"},
        {"n_gd_update_actor": 1.5},
        {"horizon_s": 0.0},
        {"action_repeat": 0},
        {"n_step": 0},
        {"critic_ensemble": 0},
        {"critic_form": "v"},
        {"critic_target": "min_all"},
        {"critic_target": "min_pair"},  # with one critic
        {"peer_recipe": "mine"},
        {"ibrl_critics": 1},
        {"critic_form": "advantage", "critic_ensemble": 2},
        {"action_repeat": 2, "dataset_in_replay": True},
    ],
)
def test_validation(changes):
    with pytest.raises(ValueError, match="invalid RacingConfig"):
        PRESETS["cpu"].replace(**changes)


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PRESETS["cpu"].alpha = 1.0


def test_cli_defaults_to_the_main_jobs_preset():
    assert parse_config([]) == PRESETS["cpu_v1"]
    assert parse_config(["--preset", "smoke"]) == PRESETS["smoke"]


def test_cli_overrides_on_top_of_preset():
    cfg = parse_config(
        [
            "--preset",
            "paper",
            "--alpha",
            "0.5",
            "--seed",
            "3",
            "--actor-hidden",
            "128",
            "64",
            "--no-boundary-augmentation",
            "--backbone-weights",
            "w.pth",
        ]
    )
    assert cfg.preset == "paper"
    assert cfg.alpha == 0.5 and cfg.seed == 3
    assert cfg.actor_hidden == (128, 64)
    assert cfg.boundary_augmentation is False
    assert cfg.backbone_weights == "w.pth"
    assert cfg.n_gd_update_critic == 12500  # untouched paper value
    assert parse_config(["--backbone-weights", "none"]).backbone_weights is None


def test_cli_help_shows_field_help(capsys):
    parser = build_parser()
    with pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    out = " ".join(capsys.readouterr().out.split())  # undo line wrapping
    assert "--n-gd-update-critic" in out
    assert "N_GD_UPDATE_CRITIC" in out
    assert "Table I: 12500" in out


def test_cli_bad_value_errors(capsys):
    with pytest.raises(SystemExit):
        parse_config(["--epochs", "many"])
    with pytest.raises(SystemExit):
        parse_config(["--boundary-augmentation", "maybe"])
    with pytest.raises(ValueError, match="epochs"):
        parse_config(["--epochs", "0"])
    for bad in ("nan", "inf", "-1"):
        with pytest.raises(ValueError, match="alpha"):
            parse_config(["--alpha", bad])


def test_booleans_are_flag_and_no_flag():
    assert parse_config(["--dataset-in-replay"]).dataset_in_replay is True
    assert parse_config(["--no-boundary-augmentation"]).boundary_augmentation is False


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--alpha", "nan"], "alpha must be finite"),
        (["--alpha", "-1"], "alpha must be >= 0"),
        (["--preset", "fast"], "invalid choice: 'fast'"),
        (["--rho-form", "l3"], "rho_form must be one of"),
        (["--critic-target", "min_pair"], "needs critic_ensemble >= 2"),
        (["--horizon-s", "-1"], "horizon_s must be > 0"),
        (["--method", "ibrl", "--ibrl-critics", "1"], "ibrl_critics must be an int >= 2"),
        (["evaluate", "--run", "no/such/run"], "no such run folder"),
        (["--resume", "--out", "no/such/run"], "no run folder"),
        (["mujoco", "--env", "NoSuchEnv-v0", "--steps", "10"], "NoSuchEnv-v0"),
        (["mujoco", "--steps", "0"], "steps must be >= 1"),
        (["sweep", "--seeds", "x"], "invalid int value"),
    ],
)
def test_command_line_errors_are_one_line_and_exit_2(argv, needle, capsys, tmp_path,
                                                     monkeypatch):
    from regq_agent.run import main

    monkeypatch.chdir(tmp_path)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("regq: error: ") and needle in lines[0], err


def test_corrupt_checkpoint_is_one_line_and_exit_2(capsys, tmp_path):
    from regq_agent.run import main

    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"not a checkpoint")
    assert main(["evaluate", "--run", str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("regq: error: checkpoint") and "corrupt" in err and "\n" not in err


def test_methods_used_by_the_training_code():
    cfg = PRESETS["smoke"]
    assert RacingConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.replace(alpha=1.0).alpha == 1.0


def test_add_config_arguments_on_own_parser():
    import argparse

    parser = argparse.ArgumentParser()
    parser.add_argument("--preset", default="cpu")
    parser.add_argument("--out")
    add_config_arguments(parser, RacingConfig, skip={"preset"})
    args = parser.parse_args(["--preset", "smoke", "--alpha", "0", "--out", "x"])
    cfg = config_from_args(args, PRESETS[args.preset])
    assert cfg.preset == "smoke" and cfg.alpha == 0.0
    assert cfg.replace(alpha=PRESETS["smoke"].alpha) == PRESETS["smoke"]


def test_paper_supervised_settings():
    p = PRESETS["paper"]
    assert p.finetune_optimizer == "sgd" and p.finetune_lr == 1e-4  # Table I supervised lr
    assert p.dataset_steer_noise == 0.0 and p.reward_scale == 1.0
