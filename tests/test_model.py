"""The PyTorch model: official layout, shapes, and the behaviour of its heads."""

from __future__ import annotations

import json

import pytest
import torch

from conftest import SHARED_REFERENCE
from ftedge.model.center_head import score_from_logits
from ftedge.model.focustrack import FocusTrack, build_model
from ftedge.model.presets import PRESETS, get_preset


def test_vitb_state_dict_is_the_official_layout() -> None:
    reference = json.loads((SHARED_REFERENCE / "focustrack_vitb_state_dict_shapes.json").read_text())
    with torch.device("meta"):
        model = FocusTrack(get_preset("vitb"))
    ours = {k: list(v.shape) for k, v in model.state_dict().items()}
    assert len(ours) == reference["num_entries"] == 471
    assert ours == reference["shapes"]


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_gives_the_graph_shapes(name: str) -> None:
    cfg = get_preset(name)
    with torch.device("meta"):
        model = FocusTrack(cfg).eval()
        sra = model.forward_sra(torch.empty(1, 3, 128, 128), torch.empty(1, 3, 256, 256))
        mask, full = model.forward_atm(sra.atm_features, full_mask=True)
    assert sra.centre_logits.shape == (1, 1, 16, 16)
    assert sra.size_map.shape == sra.offset_map.shape == (1, 2, 16, 16)
    assert sra.presence_logits.shape == (1, 2)
    assert [f.shape for f in sra.atm_features] == [(1, 256, cfg.embed_dim)] * 3
    assert mask.shape == (1, 1, 16, 16) and full is not None and full.shape == (1, 1, 256, 256)


def test_mask_multiplies_the_logits_before_the_sigmoid() -> None:
    logits = torch.full((1, 1, 16, 16), 3.0)
    assert torch.allclose(score_from_logits(logits, torch.zeros_like(logits)), torch.tensor(0.5))
    assert torch.allclose(score_from_logits(logits, None), torch.sigmoid(torch.tensor(3.0)))
    assert score_from_logits(torch.full((1,), 50.0), None).item() == pytest.approx(1 - 1e-4)


def test_atm_mask_is_scaled_by_the_uav_probability() -> None:
    model = build_model(get_preset("micro"), seed=3)
    z, x = torch.rand(1, 3, 128, 128), torch.rand(1, 3, 256, 256)
    with torch.no_grad():
        feats = model.forward_sra(z, x).atm_features
        mask, _ = model.forward_atm(feats)
        assert 0.0 <= mask.min() and mask.max() <= 1.0
        # Drive the class head to "no object": the mask must vanish everywhere.
        model.decoder.class_embed.bias.copy_(torch.tensor([-30.0, 30.0]))
        assert model.forward_atm(feats)[0].max() < 1e-12
        # Certain UAV: the mask is exactly the sigmoid of the summed stage maps (not constant).
        model.decoder.class_embed.bias.copy_(torch.tensor([30.0, -30.0]))
        certain = model.forward_atm(feats)[0]
    assert certain.std() > 0 and torch.all(certain >= mask - 1e-6)


def test_atm_stages_run_deepest_first() -> None:
    """The deepest feature (after the final norm) is what the first stage projects."""
    model = build_model(get_preset("micro"), seed=4)
    feats = [torch.randn(1, 256, 64) for _ in range(3)]
    seen = []
    hook = model.decoder.input_proj_1.register_forward_hook(lambda m, i, o: seen.append(i[0]))
    with torch.no_grad():
        model.forward_atm(feats)
    hook.remove()
    assert torch.equal(seen[0], feats[-1])


def test_presence_head_reads_cls_and_search_tokens_only() -> None:
    model = build_model(get_preset("micro"), seed=5)
    tokens = torch.randn(1, 1 + 64 + 256, 64)
    changed = tokens.clone()
    changed[:, 1:65] += 10.0  # template tokens
    with torch.no_grad():
        assert torch.equal(model.cls_head(tokens), model.cls_head(changed))
        changed[:, 0] += 1.0  # the CLS token
        assert not torch.equal(model.cls_head(tokens), model.cls_head(changed))


def test_forward_without_atm_is_the_plain_sigmoid() -> None:
    model = build_model(get_preset("micro"), seed=6)
    z, x = torch.rand(1, 3, 128, 128), torch.rand(1, 3, 256, 256)
    with torch.no_grad():
        plain = model(z, x, use_atm=False)
        sra = model.forward_sra(z, x)
    assert "mask" not in plain
    assert torch.allclose(plain["score_map"], score_from_logits(sra.centre_logits, None))


def test_seeded_weights_repeat_within_one_process() -> None:
    """Every parameter, the constructor-initialised Convs and decoder attention included, comes
    from the seed: two models with one seed are equal, another seed differs everywhere."""
    torch.rand(7)  # move the global RNG between the calls, as a real caller does
    first = build_model(get_preset("micro"), seed=21).state_dict()
    torch.rand(7)
    second = build_model(get_preset("micro"), seed=21).state_dict()
    other = build_model(get_preset("micro"), seed=22).state_dict()
    assert all(torch.equal(first[k], second[k]) for k in first)
    assert "backbone.patch_embed.proj.weight" in first
    random_init = [k for k, v in first.items() if v.dim() > 1]
    assert all(not torch.equal(first[k], other[k]) for k in random_init)
