"""DCBC+REPTILE (Table 4): the outer update by hand, and a killed run resuming to the uninterrupted result."""

import copy
import json

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

import lerobot_dcrl.training.reptile as reptile
from datasets_build.export import DEFAULT_REPO_ID
from lerobot_dcrl.training.reptile import ReptileSettings, build_policy, meta_train

TINY = ReptileSettings(inner_updates=2, outer_updates=4, batch_size=4, save_every=2, meta_learning_rate=0.5)


def _fresh(root):
    torch.manual_seed(0)
    return build_policy(DEFAULT_REPO_ID, root)


def test_the_outer_update_moves_meta_learning_rate_of_the_way_to_the_adapted_weights(exported_root):
    policy, _ = _fresh(exported_root)
    by_hand = copy.deepcopy(policy)
    before = {n: p.detach().clone() for n, p in policy.named_parameters()}
    state = reptile.outer_update(policy.train(), policy.bank, TINY, index=7)

    rng = np.random.default_rng([TINY.seed, 7])
    torch.manual_seed(int(rng.integers(2**31)))
    assert str(rng.choice(by_hand.bank.tasks)) == state["task"]
    reptile.adapt_to_task(by_hand.train(), by_hand.bank, state["task"], TINY, rng)
    for name, parameter in policy.named_parameters():
        adapted = dict(by_hand.named_parameters())[name]
        torch.testing.assert_close(parameter, before[name] + 0.5 * (adapted - before[name]))
    assert any(not torch.equal(p, before[n]) for n, p in policy.named_parameters())


def test_a_killed_run_resumes_to_the_uninterrupted_weights(exported_root, tmp_path, monkeypatch):
    policy, processors = _fresh(exported_root)
    uninterrupted = meta_train(policy, processors, TINY, tmp_path / "whole")
    assert uninterrupted.name == "000004" and (uninterrupted / "pretrained_model" / "config.json").is_file()
    assert (uninterrupted / "pretrained_model" / "policy_preprocessor.json").is_file()

    outer_update = reptile.outer_update

    def killed_at_the_fourth(policy, bank, settings, index):
        if index == 3:
            raise KeyboardInterrupt
        return outer_update(policy, bank, settings, index)

    monkeypatch.setattr(reptile, "outer_update", killed_at_the_fourth)
    policy, processors = _fresh(exported_root)
    with pytest.raises(KeyboardInterrupt):
        meta_train(policy, processors, TINY, tmp_path / "killed")
    assert [p.name for p in (tmp_path / "killed" / "checkpoints").iterdir()] == ["000002"]
    monkeypatch.undo()

    torch.manual_seed(123)  # another initialisation: the checkpoint's weights must replace it
    policy, processors = build_policy(DEFAULT_REPO_ID, exported_root)
    resumed = meta_train(policy, processors, TINY, tmp_path / "killed")
    assert json.loads((resumed / reptile.STATE_FILE).read_text())["outer_update"] == 4
    for name, value in load_file(str(uninterrupted / "pretrained_model" / "model.safetensors")).items():
        torch.testing.assert_close(
            load_file(str(resumed / "pretrained_model" / "model.safetensors"))[name], value
        )

    with pytest.raises(ValueError, match="other settings"):
        meta_train(policy, processors, ReptileSettings(outer_updates=5), tmp_path / "killed")
