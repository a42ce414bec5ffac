"""uavdc/algorithms.py: the one registry that names, labels and roles come from."""

from __future__ import annotations

import pytest

from uavdc import algorithms as reg
from uavdc.algorithms import Algorithm


def test_roles_partition_the_registry_as_the_paper_does():
    assert reg.PROPOSALS == ("rla", "alo")
    assert reg.BENCHMARKS == ("ddqn_alo", "fbs")
    assert reg.PAPER_ALGORITHMS == ("rla", "alo", "ddqn_alo", "fbs")
    assert set(reg.REFERENCE_ALGORITHMS) == {"random", "greedy", "greedy_codebook"}
    assert "rla_sca" in reg.EXTRA_ALGORITHMS
    every = (*reg.PAPER_ALGORITHMS, *reg.REFERENCE_ALGORITHMS, *reg.EXTRA_ALGORITHMS)
    assert sorted(every) == sorted(reg.ALGORITHMS)  # each in exactly one role


def test_labels_come_from_the_registry_and_unknown_names_pass_through():
    assert reg.algorithm_label("rla_sca") == reg.ALGORITHMS["rla_sca"].label == "RLA (SCA)"
    assert reg.algorithm_label("ddqn_alo") == "DDQN-ALO"
    assert reg.algorithm_label("not_registered") == "not_registered"
    assert Algorithm("x", "mmse", "fdqn").label == "x"  # empty label: the name


def test_order_puts_proposals_and_extras_first_then_benchmarks_then_references():
    order = reg.order_algorithms(["random", "fbs", "zzz", "rla_sca", "greedy", "alo", "rla"])
    assert order == ["rla", "rla_sca", "alo", "fbs", "greedy", "random", "zzz"]


def test_an_appended_variant_lands_before_the_benchmarks(monkeypatch):
    variant = Algorithm("alo_mmse", "mmse", "fdqn", label="ALO (MMSE)", role="extra")
    registry = {**reg.ALGORITHMS, variant.name: variant}
    order = sorted(registry, key=lambda n: reg._ORDER_RANK[registry[n].role])
    assert order.index("alo_mmse") < order.index("ddqn_alo")
    assert order[-3:] == ["greedy", "random", "greedy_codebook"]


@pytest.mark.parametrize("kwargs, field", [
    ({"beamformer": "zf"}, "beamformer='zf'"),
    ({"learner": "ppo"}, "learner='ppo'"),
    ({"role": "baseline"}, "role='baseline'"),
    ({"learner": None}, "policy=None"),
    ({"policy": "greedy"}, "give exactly one"),
])
def test_a_bad_entry_is_refused_naming_the_field(kwargs, field):
    args = {"name": "bad", "beamformer": "mmse", "learner": "fdqn", **kwargs}
    with pytest.raises(ValueError, match="bad") as err:
        Algorithm(**args)
    assert field in str(err.value)


def test_unknown_role_and_name_raise():
    with pytest.raises(ValueError, match="role='ours'"):
        reg.algorithms_with_role("ours")
    with pytest.raises(ValueError, match="algorithm='nope'"):
        reg.get_algorithm("nope")
