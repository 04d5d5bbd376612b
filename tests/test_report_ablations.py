"""relags.report.paper.ABLATION_FACTS: the paper's ablation directions as data."""

import math

from relags.report.paper import ABLATION_FACTS, moves_like_paper


def test_every_ablation_fact_is_consistent_with_the_papers_printed_numbers():
    for f in ABLATION_FACTS:
        assert f.direction in (-1, 0, 1)
        if f.paper is not None:
            v, ref = f.paper
            assert (v > ref) - (v < ref) == f.direction, f
        assert f.variant is not None or f.measured_by, f


def test_ablation_facts_cover_the_five_ablations_and_name_known_variants():
    from flows.benchmark import load_variants

    assert {f.ablation for f in ABLATION_FACTS} == {"mwp", "rofa", "tau_lang", "hierarchy", "relation_guidance"}
    known = load_variants()
    assert all(f.variant in known and f.reference in known for f in ABLATION_FACTS if f.variant is not None)


def test_moves_like_paper_compares_signs_and_is_undefined_for_nan():
    rofa_pred5 = next(f for f in ABLATION_FACTS if (f.ablation, f.metric, f.k) == ("rofa", "predicate_recall", 5.0))
    assert rofa_pred5.direction == 0
    assert moves_like_paper(rofa_pred5, 0.87, 0.87) is True and moves_like_paper(rofa_pred5, 0.86, 0.87) is False
    mwp = ABLATION_FACTS[0]
    assert moves_like_paper(mwp, 0.7, 0.6) is False and moves_like_paper(mwp, math.nan, 0.6) is None
