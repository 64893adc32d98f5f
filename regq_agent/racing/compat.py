"""Whether a checkpoint may be resumed, or a run initialised from it, under a configuration."""

from __future__ import annotations

from regq_agent.cli import UsageError
from regq_agent.racing.config import RacingConfig, to_dict

__all__ = ["RL_OPTIONS", "check_compatible"]

#: config fields read only by the RL stage's options (free to differ under --init-from)
RL_OPTIONS = ("rho_form", "weight_form", "boundary_weight", "critic_warmup_steps",
              "actor_dataset_share", "actor_lr_warmup_steps", "rl_soft_update",
              "explore_episodes", "explore_steer_noise", "critic_layer_norm", "method",
              "td3bc_lambda", "rl_keep_best", "horizon_s", "action_repeat", "critic_form",
              "n_step", "critic_ensemble", "critic_target", "peer_recipe",
              "ibrl_critics", "residual_bound", "schedule")


def check_compatible(cfg: RacingConfig, other: RacingConfig, source: object,
                     same_run: bool) -> None:
    """Refuse to resume (or initialise) from a checkpoint made with another configuration."""
    mine, theirs = to_dict(cfg), to_dict(other)
    free = {"epochs", "stop_after_pretrain", "torch_threads", "tensorboard", "report_videos",
            "eval_episodes", "curve_samples"}
    if not same_run:  # --init-from: fields read only by the epochs (stage 5) may differ
        free |= {"preset", "alpha", "rho_eps", "boundary_augmentation", "boundary_mode",
                 "n_gd_update_critic",
                 "n_gd_update_actor", "actor_lr", "critic_lr", "gamma", "reward_scale",
                 "replay_capacity", "critic_hidden", "n_testing_episodes",
                 "dataset_in_replay", *RL_OPTIONS}
    diff = sorted(k for k in mine if k not in free and mine[k] != theirs.get(k))
    if diff:
        raise UsageError(f"checkpoint {source} was made with another configuration "
                         f"(differs in {', '.join(diff)})")
