"""What the motor map reads of a settled pattern (neffer.perception.features): the paper's
first-layer output has no gradient at the hand-set templates, the state features do."""

from __future__ import annotations

import pytest
import torch

from neffer import FEATURES, RDCNN, afferent_map, feature_dim, pattern_feature, sensor_like
from neffer.perception.settle import settle


def _settled(net: RDCNN):
    x0 = afferent_map(sensor_like(16, torch.Generator().manual_seed(0)))
    return settle(net, x0.to(net.A.dtype))


@pytest.mark.parametrize("name, width", [("output", 25), ("state", 50), ("tanh", 50)])
def test_widths_and_values(name, width):
    net = RDCNN().double()
    res = _settled(net)
    v = pattern_feature(res, name)
    assert v.shape == (16, width) == (16, feature_dim(name, 5))
    if name == "output":
        assert torch.equal(v, res.pattern.reshape(16, -1))
    elif name == "tanh":
        assert torch.equal(v, torch.tanh(res.state.reshape(16, -1))) and v.abs().max() < 1


@pytest.mark.parametrize("name", sorted(FEATURES))
def test_only_the_state_features_carry_a_gradient(name):
    net = RDCNN().double()
    pattern_feature(_settled(net), name).square().sum().backward()
    norm = float(net.A.grad.norm())
    # the first layer settles saturated: its outputs do not move with the templates
    assert (norm == 0.0) if name == "output" else (norm > 1e-3)


def test_unknown_feature_is_refused():
    with pytest.raises(ValueError, match="feature must be one of"):
        feature_dim("pixels", 5)
