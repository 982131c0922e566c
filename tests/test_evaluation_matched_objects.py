"""Table 4.3 compares its rows over the same objects: an object where one row has no lifts is
left out of every row's pool, named in the caption, and the GSR ordering compares those pools."""

from __future__ import annotations

import numpy as np

from drake_grasp.evaluation.measurements import ObjectMeasurements, PairingMeasurement
from drake_grasp.evaluation.metrics import Rate
from drake_grasp.evaluation.summaries import matched_objects, pairing_evaluations, summarize
from drake_grasp.reporting.experiment_page import (
    ProtocolSection,
    experiment_markdown,
    gsr_ordering,
)
from drake_grasp.reporting.report_content import headline, headline_lines, pairing_table


def _pairing(gsr: tuple[int, int], fce: tuple[int, int] = (10, 10)) -> PairingMeasurement:
    rates = {"fce": Rate(*fce), "gcr": Rate(0, fce[1]), "gsr": Rate(*gsr)}
    return PairingMeasurement(rates, {}, distinct_singles=2 * fce[1])


def _object(name: str, pairings: dict[str, PairingMeasurement]) -> ObjectMeasurements:
    k = 4
    return ObjectMeasurements(
        name=name,
        file=f"{name}.h5",
        category=name,
        grippers=("panda_hand", "panda_hand"),
        preset="physical",
        mass=1.0,
        pairs_kept=100,
        pairs_labelled=200,
        pairs_passing=0 if pairings["fc_selected"].rates["gsr"].total == 0 else 50,
        counts_complete=True,
        sim_index=np.arange(k),
        sim_label=np.array([True, True, False, False]),
        sim_fce=np.array([True, True, False, False]),
        sim_collision=np.zeros(k, bool),
        sim_gsr=np.array([True, False, True, False]),
        sim_reason=np.array(["pass", "slipped", "pass", "slipped"]),
        sim_qualities={"q_volume": np.array([0.4, 0.3, 0.2, 0.1])},
        pairings=pairings,
        colliding_pairs=np.zeros((0, 2, 4, 4)),
        seconds=1.0,
        key={},
    )


def _objects() -> list[ObjectMeasurements]:
    # "shelf" has no passing pair: no selected pairs, so no lifts there, and its farthest pairs
    # mostly fail. Pooled over all three objects farthest would be 45/90 = 50 %, below the
    # selected 40/60 = 67 %; over the two objects every row has, 40/60 = 67 %: level.
    lifted = {"random": (10, 30), "farthest": (20, 30), "fc_selected": (20, 30)}
    a = _object("bar", {p: _pairing(g) for p, g in lifted.items()})
    b = _object("tray", {p: _pairing(g) for p, g in lifted.items()})
    shelf = {
        "random": _pairing((0, 30)),
        "farthest": _pairing((5, 30)),
        "fc_selected": _pairing((0, 0), fce=(0, 0)),
    }
    return [a, _object("shelf", shelf), b]


def test_an_object_where_one_row_has_no_lifts_leaves_every_row_and_is_named():
    objects = _objects()
    matched = matched_objects(objects)
    assert matched.names == ["bar", "tray"]
    assert matched.excluded == {"shelf": "no lifted pairs of Force-closure selected (DG16M)"}
    summary = summarize(objects)
    assert summary.objects == 3 and summary.matched == ("bar", "tray")
    assert summary.pairings["farthest"]["gsr"] == Rate(40, 60)  # not 45/90
    assert summary.pairings["random"]["gsr"] == Rate(20, 60)
    assert summary.pairings["fc_selected"]["gsr"] == Rate(40, 60)
    assert summary.distinct_singles["farthest"] == 40
    evaluations = pairing_evaluations(objects)
    for p in ("random", "farthest", "fc_selected"):
        assert [o["object"] for o in evaluations[p]["objects"]] == ["bar", "tray"]
        assert evaluations[p]["gsr"]["total"] == 60
    # The label against the lift is not a comparison of rows: every object's lifted pairs.
    assert evaluations["lifted"]["gsr"]["total"] == 12
    assert summary.agreement.n == 12
    assert summary.to_dict()["pairings_excluded"] == matched.excluded


def test_the_ordering_line_and_the_captions_say_which_objects_are_compared():
    objects = _objects()
    summary = summarize(objects)
    line = gsr_ordering(summary)
    # Matched pools: farthest and selected are level (40/60 each), not farthest < selected.
    assert line.startswith("GSR ordering over the same 2 objects")
    assert "random < farthest" in line and "farthest = fc_selected" in line
    evaluations = pairing_evaluations(objects)
    page = experiment_markdown(
        [ProtocolSection(summary, evaluations, "LiftConfig()", 1.0)],
        title="t",
        commands=["c"],
        settings="s",
        wall_seconds=1.0,
    )
    caption = (
        "over the 2 objects where every row has lifts; excluded: shelf (no lifted pairs of "
        "Force-closure selected (DG16M))"
    )
    assert caption in page
    assert "| 66.7 (40/60)" in page  # farthest's GSR cell, matched
    table = pairing_table(evaluations, summary, objects, table_pairs=10, table_sim_pairs=30)
    assert caption in table.caption
    lines = headline_lines(headline(objects, summary, evaluations, seconds=1.0))
    assert any(caption in line for line in lines)


def test_when_every_row_has_lifts_everywhere_nothing_is_excluded():
    lifted = {"random": (1, 2), "farthest": (1, 2), "fc_selected": (2, 2)}
    objects = [_object(n, {p: _pairing(g) for p, g in lifted.items()}) for n in ("a", "b")]
    summary = summarize(objects)
    assert summary.matched == ("a", "b") and summary.excluded == {}
    assert summary.matched_caption() == "over the 2 objects where every row has lifts"
