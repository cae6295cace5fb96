"""The end of phase 1: the weights' signature, the stable stop criterion, the pruning rules."""

from __future__ import annotations

import pytest
import torch

from neffer.protocol.phase1 import PRUNE_RULES, Stability, choose_pruned, signature
from neffer.sensing import CS_NAMES

M = torch.tensor([[30.0, 32.0, 28.0, 0.5, -0.2, 0.1, 3.0, -25.0, -12.0]], dtype=torch.float64)


def test_signature_ignores_weights_below_the_tolerance():
    sign, order = signature(M, tol=0.05)  # 0.05 * 32 = 1.6: L, R, BL count as 0
    assert sign.tolist() == [[1, 1, 1, 0, 0, 0, 1, -1, -1]]
    # the small weights trading places changes nothing; crossing the tolerance does
    swapped = M.clone()
    swapped[0, 3], swapped[0, 4] = -0.3, 0.6
    assert all(torch.equal(a, b) for a, b in zip(signature(swapped, 0.05), (sign, order),
                                                     strict=True))
    grown = M.clone()
    grown[0, 4] = 5.0
    assert not torch.equal(signature(grown, 0.05)[1], order)
    assert signature(M, tol=0.0)[0][0, 4] == -1


def test_stability_counts_updates_without_a_change_and_restarts_on_one():
    st = Stability(2, len(CS_NAMES), tol=0.05)
    m = M.repeat(2, 1)
    both, first = torch.tensor([True, True]), torch.tensor([True, False])
    assert st.update(m, both).tolist() == [0, 0]  # the first signature held
    for k in range(1, 4):
        assert st.update(m * (1 + 0.01 * k), first).tolist() == [k, 0]  # scaling keeps it
    flipped = m.clone()
    flipped[0, 7] = 40.0  # h turns positive: the signature changes
    assert st.update(flipped, both).tolist() == [0, 1]
    # a checkpoint restores the count exactly
    again = Stability(2, len(CS_NAMES), tol=0.05)
    again.load_state_dict(st.state_dict())
    assert torch.equal(again.update(flipped, both), st.update(flipped, both))


@pytest.mark.parametrize("rule, want", [("lowest", ["L", "R", "BL"]),
                                        ("highest", ["F", "FL", "FR"])])
def test_magnitude_rules_prune_by_the_absolute_weight(rule, want):
    none = torch.zeros(1, len(CS_NAMES), dtype=torch.bool)
    out = choose_pruned(rule, 3, M, none, seeds=[0])
    assert [c for c, x in zip(CS_NAMES, out[0].tolist(), strict=True) if x] == want


def test_already_pruned_cs_stay_and_are_not_counted():
    pruned = torch.zeros(1, len(CS_NAMES), dtype=torch.bool)
    pruned[0, CS_NAMES.index("T")] = True
    out = choose_pruned("highest", 2, M.masked_fill(pruned, 0.0), pruned, seeds=[0])
    assert [c for c, x in zip(CS_NAMES, out[0].tolist(), strict=True) if x] == ["F", "FL", "T"]


def test_random_rule_is_reproducible_per_seed_and_draw():
    none = torch.zeros(2, len(CS_NAMES), dtype=torch.bool)
    m = M.repeat(2, 1)
    a = choose_pruned("random", 4, m, none, seeds=[3, 4], draw=0)
    assert torch.equal(a, choose_pruned("random", 4, m, none, seeds=[3, 4], draw=0))
    assert (a.sum(dim=1) == 4).all()
    draws = {tuple(choose_pruned("random", 4, m, none, seeds=[3, 4], draw=d)[0].tolist())
             for d in range(6)}
    assert len(draws) > 1
    # robot 1's draw is its seed's, whatever the batch beside it
    alone = choose_pruned("random", 4, M, none[:1], seeds=[4], draw=0)
    assert torch.equal(alone[0], a[1])


def test_bad_rule_or_too_many_are_refused():
    none = torch.zeros(1, len(CS_NAMES), dtype=torch.bool)
    with pytest.raises(ValueError, match="pruning rule must be one of"):
        choose_pruned("median", 1, M, none, seeds=[0])
    with pytest.raises(ValueError, match="cannot prune 10 more"):
        choose_pruned("lowest", 10, M, none, seeds=[0])
    assert set(PRUNE_RULES) == {"lowest", "highest", "random"}
