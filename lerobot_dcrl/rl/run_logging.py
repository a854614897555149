"""What an RL run reports each update besides metrics.jsonl: its log line, and W&B (as lerobot-train logs)."""


def wandb_logger(cfg, is_main_process: bool):
    """LeRobot's ``WandBLogger`` for the run when ``--wandb.enable=true`` (the main process only), else None."""
    if not (cfg.wandb.enable and is_main_process):
        return None
    from lerobot.common.wandb_utils import WandBLogger

    return WandBLogger(cfg)


def finish_wandb(logger) -> None:
    if logger is not None:
        import wandb

        wandb.finish()


def log_to_wandb(logger, row: dict) -> None:
    """One metrics.jsonl row to W&B at step = frames: the training figures under train/, the held-out
    evaluation's under eval/."""
    numbers = {k: v for k, v in row.items() if isinstance(v, int | float)}
    logger.log_dict({k: v for k, v in numbers.items() if not k.startswith("eval_")}, step=row["frames"])
    held_out = {k.removeprefix("eval_"): v for k, v in numbers.items() if k.startswith("eval_")}
    if held_out:
        logger.log_dict(held_out, step=row["frames"], mode="eval")


def log_line(row: dict) -> str:
    keys = ("update", "frames", "return", "success", "policy_loss", "value_loss", "entropy", "approx_kl", "fps",
            "rollout_s", "update_s", "eval_success", "eval_return")  # fmt: skip
    return " ".join(
        f"{k}={row[k]:.4g}" if isinstance(row[k], float) else f"{k}={row[k]}" for k in keys if k in row
    )
