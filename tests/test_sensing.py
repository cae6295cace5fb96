"""The sensing block: eq. (1) scaling, the CS vector and the afferent map of Fig. 2b."""

from __future__ import annotations

import math

import pytest
import torch

from neffer import (
    AFFERENT_CELLS,
    CS_NAMES,
    OBSTACLE_SENSORS,
    Scaling,
    afferent_map,
    cs_vector,
    pruned_mask,
    scale,
    sensor_like,
)


@pytest.mark.parametrize("out, gamma, want", [
    (0.0, 0.1, 1.0), (10.0, 0.1, math.exp(-1.0)), (math.inf, 0.1, 0.0), (-30.0, 0.1, math.exp(-3)),
])
def test_eq1_scaling(out, gamma, want):
    assert scale(torch.tensor(out), gamma).item() == pytest.approx(want)


def test_nan_reading_is_rejected():
    with pytest.raises(ValueError, match="NaN"):
        scale(torch.tensor([1.0, math.nan]), 0.1)


def test_cs_vector_orders_and_scales_each_kind():
    g = Scaling(obstacle=0.1, target=0.01, orientation=0.02)
    dist = torch.tensor([0.0, 10.0, math.inf, 5.0, 5.0, 5.0, 5.0])
    cs = cs_vector(dist, torch.tensor(100.0), torch.tensor(-90.0), g)
    assert cs.shape == (len(CS_NAMES),)
    assert cs[0] == 1.0 and cs[1] == pytest.approx(math.exp(-1)) and cs[2] == 0.0
    assert cs[7] == pytest.approx(math.exp(-1)) and cs[8] == pytest.approx(math.exp(-1.8))


def test_cs_vector_takes_any_number_of_obstacle_sensors_and_puts_the_target_last():
    g = Scaling(obstacle=0.1, target=0.01, orientation=0.02)
    cs = cs_vector(torch.full((3, 9), 10.0), torch.full((3,), 100.0), torch.zeros(3), g)
    assert cs.shape == (3, 11)
    assert torch.allclose(cs[:, :9], torch.tensor(math.exp(-1.0)))
    assert torch.allclose(cs[:, 9], torch.tensor(math.exp(-1.0))) and bool((cs[:, 10] == 1).all())


def test_cs_vector_rejects_no_obstacle_sensors():
    with pytest.raises(ValueError, match=r"S >= 1 obstacle sensors"):
        cs_vector(torch.zeros(3, 0), torch.zeros(3), torch.zeros(3))


@pytest.mark.parametrize("field", ["obstacle", "target", "orientation"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.inf])
def test_bad_gamma_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"Scaling.{field}"):
        Scaling(**{field: value})


def test_afferent_map_sets_the_eleven_cells_of_fig_2b():
    cs = torch.arange(1.0, 10.0)
    x0 = afferent_map(cs)
    assert x0.shape == (2, 5, 5)
    assert torch.count_nonzero(x0[1]) == 0
    assert torch.count_nonzero(x0[0]) == 11
    for i, name in enumerate(CS_NAMES):
        for r, c in AFFERENT_CELLS[name]:
            assert x0[0, r, c] == cs[i]


def test_afferent_map_is_the_robots_mirror_symmetry():
    # Mirroring the robot left-right swaps FL/FR, L/R, BL/BR: the grid flips its columns.
    cs = torch.rand(9, generator=torch.Generator().manual_seed(0))
    swap = {"FL": "FR", "FR": "FL", "L": "R", "R": "L", "BL": "BR", "BR": "BL"}
    mirrored = torch.stack([cs[CS_NAMES.index(swap.get(n, n))] for n in CS_NAMES])
    assert torch.equal(afferent_map(mirrored), afferent_map(cs).flip(-1))


@pytest.mark.parametrize("cs, size, match", [
    (torch.zeros(4, 8), 5, r"\(\.\.\., 9\)"), (torch.zeros(9), 4, "size must be an int >= 5"),
])
def test_afferent_map_rejects_bad_input(cs, size, match):
    with pytest.raises(ValueError, match=match):
        afferent_map(cs, size=size)


def test_afferent_map_stretches_onto_larger_grids():
    x0 = afferent_map(torch.ones(9), size=9)
    assert x0[0, 0, 0] == x0[0, 8, 8] == x0[0, 0, 4] == 1 and torch.count_nonzero(x0) == 11


def test_sensor_like_inputs_are_reproducible_and_in_range():
    a = sensor_like(500, torch.Generator().manual_seed(1))
    b = sensor_like(500, torch.Generator().manual_seed(1))
    assert torch.equal(a, b)
    assert a.shape == (500, 9) and a.min() >= 0 and a.max() <= 1
    blank = (a[:, : len(OBSTACLE_SENSORS)] == 0).float().mean()
    assert 0.4 < blank < 0.6  # p_none = 0.5
    with pytest.raises(ValueError, match="p_none"):
        sensor_like(3, p_none=1.5)


def test_afferent_map_batched_matches_single_and_keeps_dtype():
    cs = torch.rand(3, 4, 9, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    x0 = afferent_map(cs, size=7)
    assert x0.shape == (3, 4, 2, 7, 7) and x0.dtype == torch.float64 and x0.is_contiguous()
    for i in range(3):
        for j in range(4):
            assert torch.equal(x0[i, j], afferent_map(cs[i, j], size=7))
    assert torch.count_nonzero(x0[..., 1, :, :]) == 0


@pytest.mark.parametrize("size", [5, 7])
@pytest.mark.parametrize("dtype", [None, torch.float32, torch.float64])
@pytest.mark.parametrize("grad", [False, True])
def test_afferent_map_casts_like_to_and_keeps_autograd(size, dtype, grad):
    # the map gives the same cells and the same rounding as casting the CS vector first;
    # with autograd it stays differentiable
    cs = torch.rand(3, 4, 9, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    cs.requires_grad_(grad)
    x0 = afferent_map(cs, size=size, dtype=dtype)
    want = afferent_map(cs.detach().to(dtype or cs.dtype).requires_grad_(), size=size)  # gather
    assert x0.dtype == (dtype or torch.float64) and x0.shape == (3, 4, 2, size, size)
    assert torch.equal(x0.detach(), want.detach())
    if grad:
        x0.sum().backward()
        assert torch.equal(cs.grad.sum(-1), torch.full((3, 4), 11.0, dtype=torch.float64))


def test_pruned_mask_names_the_cs_and_refuses_others():
    mask = pruned_mask(["T", "FL"])
    assert [c for c, x in zip(CS_NAMES, mask.tolist(), strict=True) if x] == ["FL", "T"]
    assert not pruned_mask([]).any()
    for bad, match in [(["front"], r"sensing.pruned: unknown CS names \['front'\]; known"),
                       (["F", "F"], "each CS may be named once"), ("F", "must be a list")]:
        with pytest.raises(ValueError, match=match):
            pruned_mask(bad)
