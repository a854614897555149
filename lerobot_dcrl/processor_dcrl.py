"""Pre- and post-processors of the ``dcrl`` policy: LeRobot's defaults (rename, batch, device).

The normalization mapping is IDENTITY for states and actions: the policy standardizes states itself, in
the history and in the demonstrations alike (see ``DcrlConfig``), so the processors only move data.
"""

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_dcrl.configuration_dcrl import DcrlConfig


def make_dcrl_pre_post_processors(
    config: DcrlConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
