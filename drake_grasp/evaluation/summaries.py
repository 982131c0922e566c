"""Pooled numbers of a folder's measurements: Table 4.3's rates, label-vs-lift agreement, AUCs.

Everything here is computed from ``ObjectMeasurements`` (no file is read, nothing simulated), so
a report or an experiment page only lays these numbers out:

* ``matched_objects``: the objects over which Table 4.3's rows are compared, those where every
  row has lifts. An object where one row has none (no pair passes force closure there, so no
  pair is selected) would otherwise count in the other rows' pools only, and the rows would
  compare different objects;
* ``pairing_evaluations``: each Table 4.3 pairing as an evaluation in the schema of
  ``drake-grasp evaluate --json`` (one row per matched object, the pooled overall row), and the
  lifted kept pairs (every object) likewise;
* ``LabelAgreement``: the file's stored force-closure label (the prediction) against the lift
  outcome (the truth) on the lifted kept pairs, with Wilson intervals on every rate;
* ``AucEstimate``: the ROC AUC of a stored quality metric (Q(G), the robust margin, ...) as a
  predictor of a held lift, with Hanley & McNeil's 95 % interval and the class sizes;
* ``ProtocolSummary``: all of it for one lift protocol.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from drake_grasp.evaluation.evaluate import EvaluationReport
from drake_grasp.evaluation.measurements import ObjectMeasurements
from drake_grasp.evaluation.metrics import (
    INVALID_POSE,
    METRICS,
    FileEvaluation,
    PairOutcomes,
    Rate,
    failure_counts,
)
from drake_grasp.evaluation.pairings import PAIRING_TITLES, PAIRINGS
from drake_grasp.evaluation.report import report_to_json
from drake_grasp.evaluation.statistics import auc_interval, roc_auc

# The predictors the experiment rates (stored quality metrics of the data set files).
PREDICTORS = ("q_volume", "robust_margin")


def _file_row(m: ObjectMeasurements, rates: dict[str, Rate], failures: dict, pairs: int):
    missing = Rate.missing("not measured")
    return FileEvaluation(
        name=m.name,
        file=m.file,
        format="drake_grasp",
        grippers=m.grippers,
        preset=m.preset,
        pairs_in_file=m.pairs_kept,
        outcomes=PairOutcomes(index=np.arange(pairs)),
        rates={k: rates.get(k, missing) for k in METRICS},
        failures=failures,
    )


def _evaluation(rows: list[FileEvaluation]) -> dict:
    overall = {k: Rate.pooled([row.rates[k] for row in rows]) for k in METRICS}
    return report_to_json(EvaluationReport(rows, overall))


def pairings_present(objects: list[ObjectMeasurements]) -> tuple[str, ...]:
    """The pairings every object was measured with, in ``PAIRINGS`` order."""
    return tuple(p for p in PAIRINGS if objects and all(p in m.pairings for m in objects))


@dataclass(frozen=True)
class MatchedObjects:
    """The objects over which the pairings are compared, and those left out.

    Attributes:
        objects: the objects where every pairing has lifted pairs (when no pairing was lifted
            on any object, where every pairing has scored pairs), in the given order.
        excluded: name -> why it is left out ("no lifted Force-closure selected (DG16M) pairs").
        pairings: the pairings compared (``pairings_present``).
    """

    objects: list[ObjectMeasurements]
    excluded: dict[str, str]
    pairings: tuple[str, ...]

    @property
    def names(self) -> list[str]:
        return [m.name for m in self.objects]

    def caption(self) -> str:
        """What the pools are (``pool_caption``)."""
        return pool_caption(len(self.objects), self.excluded)


def pool_caption(matched: int, excluded: dict[str, str]) -> str:
    """The pools' description: 'over the N objects where every row has lifts; excluded: a
    (why), b (why)'."""
    text = f"over the {matched} object{'' if matched == 1 else 's'} where every row has lifts"
    if excluded:
        text += "; excluded: " + ", ".join(f"{k} ({v})" for k, v in excluded.items())
    return text


def matched_objects(objects: list[ObjectMeasurements]) -> MatchedObjects:
    """The objects where every pairing present has lifted pairs (see ``MatchedObjects``)."""
    present = pairings_present(objects)
    lifted_any = any(m.pairings[p].rates["gsr"].total for m in objects for p in present)
    metric = "gsr" if lifted_any else "fce"
    kept, excluded = [], {}
    for m in objects:
        lacking = [p for p in present if m.pairings[p].rates[metric].total == 0]
        if lacking:
            what = "lifted" if lifted_any else "scored"
            rows = ", ".join(PAIRING_TITLES[p] for p in lacking)
            excluded[m.name] = f"no {what} pairs of {rows}"
        else:
            kept.append(m)
    return MatchedObjects(kept, excluded, present)


def pairing_evaluations(objects: list[ObjectMeasurements]) -> dict[str, dict]:
    """Pairing name (and "lifted") -> evaluation JSON (``drake-grasp evaluate --json`` schema).

    The pairings' rows are the matched objects (``matched_objects``), so that every pairing is
    pooled over the same objects; "lifted" (the kept pairs lifted against their label) has
    every object.
    """
    out = {}
    matched = matched_objects(objects)
    for p in matched.pairings:
        rows = []
        for m in matched.objects:
            measured = m.pairings[p]
            rows.append(
                _file_row(m, measured.rates, measured.failures, measured.rates["fce"].total)
            )
        out[p] = _evaluation(rows)
    rows = []
    for m in objects:
        n = len(m.sim_gsr)
        rates = {
            "fce": Rate(int(m.sim_fce.sum()), n),
            "gcr": Rate(int(m.sim_collision.sum()), n),
            "gsr": Rate(int(m.sim_gsr.sum()), n),
        }
        failures = failure_counts(PairOutcomes(index=m.sim_index, gsr_reason=m.sim_reason))
        rows.append(_file_row(m, rates, failures, n))
    out["lifted"] = _evaluation(rows)
    return out


@dataclass(frozen=True)
class LabelAgreement:
    """Force-closure label (predicted positive: stable) against the lift (actual: held).

    Attributes:
        tp: stable and held. fp: stable, failed (the label over-promises).
        fn: not stable, held anyway. tn: not stable, failed.
        invalid: lifted pairs left out because their pose is invalid.
    """

    tp: int
    fp: int
    fn: int
    tn: int
    invalid: int = 0

    @property
    def n(self) -> int:
        return self.tp + self.fp + self.fn + self.tn

    @property
    def agreement(self) -> Rate:
        """(tp + tn) of n."""
        return Rate(self.tp + self.tn, self.n)

    @property
    def success_given_stable(self) -> Rate:
        """The lift success of the pairs the label calls stable: tp of tp + fp."""
        return Rate(self.tp, self.tp + self.fp)

    @property
    def success_given_unstable(self) -> Rate:
        """The lift success of the pairs the label rejects: fn of fn + tn."""
        return Rate(self.fn, self.fn + self.tn)

    @staticmethod
    def of(objects: list[ObjectMeasurements]) -> LabelAgreement:
        """Over the lifted kept pairs of all objects (invalid poses left out)."""
        label = np.concatenate([m.sim_label for m in objects]) if objects else np.zeros(0, bool)
        held = np.concatenate([m.sim_gsr for m in objects]) if objects else np.zeros(0, bool)
        reason = np.concatenate([m.sim_reason for m in objects]) if objects else np.zeros(0, str)
        ok = reason != INVALID_POSE
        label, held = label[ok], held[ok]
        return LabelAgreement(
            tp=int((label & held).sum()),
            fp=int((label & ~held).sum()),
            fn=int((~label & held).sum()),
            tn=int((~label & ~held).sum()),
            invalid=int((~ok).sum()),
        )

    def to_dict(self) -> dict:
        return {
            "tp": self.tp,
            "fp": self.fp,
            "fn": self.fn,
            "tn": self.tn,
            "n": self.n,
            "invalid": self.invalid,
            "agreement": self.agreement.to_dict(),
            "success_given_stable": self.success_given_stable.to_dict(),
            "success_given_unstable": self.success_given_unstable.to_dict(),
        }


@dataclass(frozen=True)
class AucEstimate:
    """The ROC AUC of a score predicting a held lift, with its 95 % interval.

    Attributes:
        predictor: the quality metric's name.
        auc: the AUC (NaN when a class is empty).
        interval: Hanley & McNeil's (low, high), or None with a NaN AUC.
        n_positive: held pairs with a finite score. n_negative: failed ones.
    """

    predictor: str
    auc: float
    interval: tuple[float, float] | None
    n_positive: int
    n_negative: int

    @staticmethod
    def of(predictor: str, scores: np.ndarray, held: np.ndarray) -> AucEstimate:
        scores = np.asarray(scores, float)
        finite = np.isfinite(scores)
        n_pos, n_neg = int((held & finite).sum()), int((~held & finite).sum())
        auc = roc_auc(np.where(finite, scores, np.nan), held)
        return AucEstimate(predictor, auc, auc_interval(auc, n_pos, n_neg), n_pos, n_neg)

    def to_dict(self) -> dict:
        return {
            "auc": self.auc if np.isfinite(self.auc) else None,
            "interval": None if self.interval is None else list(self.interval),
            "n_positive": self.n_positive,
            "n_negative": self.n_negative,
            "method": "Hanley-McNeil 1982, 95 %",
        }


def predictor_aucs(
    objects: list[ObjectMeasurements],
    predictors: tuple[str, ...] = PREDICTORS,
    *,
    stable_only: bool = False,
) -> dict[str, AucEstimate]:
    """Predictor -> AUC for a held lift over the lifted kept pairs (valid poses; with
    ``stable_only`` the pairs labelled stable only, as the thesis' Fig. 4.4)."""
    out = {}
    for name in predictors:
        parts = [m for m in objects if name in m.sim_qualities]
        if not parts:
            continue
        scores = np.concatenate([m.sim_qualities[name] for m in parts])
        held = np.concatenate([m.sim_gsr for m in parts])
        keep = np.concatenate([m.sim_reason != INVALID_POSE for m in parts])
        if stable_only:
            keep &= np.concatenate([m.sim_label for m in parts])
        out[name] = AucEstimate.of(name, scores[keep], held[keep])
    return out


@dataclass
class ProtocolSummary:
    """The pooled numbers of one lift protocol's measurements.

    Attributes:
        protocol: the protocol's name (as the caller gave it).
        objects: objects measured.
        pairings: pairing -> "fce", "gcr", "gsr" -> Rate pooled over the matched objects
            (``matched_objects``: every pairing over the same objects).
        distinct_singles: pairing -> distinct single-arm poses its scored pairs use (matched
            objects).
        agreement: the stored label against the lift on the lifted kept pairs.
        aucs: predictor -> AUC over the lifted kept pairs.
        aucs_given_stable: predictor -> AUC over the lifted kept pairs labelled stable.
        seconds: time the measurements took (sum over objects, cached ones included), s.
        matched: the names of the objects the pairings are pooled over.
        excluded: name -> why an object is not in the pairings' pools.
    """

    protocol: str
    objects: int
    pairings: dict[str, dict[str, Rate]]
    distinct_singles: dict[str, int]
    agreement: LabelAgreement
    aucs: dict[str, AucEstimate]
    aucs_given_stable: dict[str, AucEstimate] = field(default_factory=dict)
    seconds: float = 0.0
    matched: tuple[str, ...] = ()
    excluded: dict[str, str] = field(default_factory=dict)

    def matched_caption(self) -> str:
        """What the pairings' pools are (``pool_caption``)."""
        return pool_caption(len(self.matched), self.excluded)

    def to_dict(self) -> dict:
        return {
            "protocol": self.protocol,
            "objects": self.objects,
            "pairings_objects": list(self.matched),
            "pairings_excluded": self.excluded,
            "pairings": {
                p: {k: r.to_dict() for k, r in rates.items()} for p, rates in self.pairings.items()
            },
            "distinct_singles": self.distinct_singles,
            "agreement": self.agreement.to_dict(),
            "aucs": {k: a.to_dict() for k, a in self.aucs.items()},
            "aucs_given_stable": {k: a.to_dict() for k, a in self.aucs_given_stable.items()},
            "seconds": self.seconds,
        }


def summarize(
    objects: list[ObjectMeasurements],
    *,
    protocol: str = "default",
    predictors: tuple[str, ...] = PREDICTORS,
) -> ProtocolSummary:
    """The pooled numbers of ``objects`` (measured under one protocol); the pairings over the
    matched objects (``matched_objects``), the lifted kept pairs over all."""
    matched = matched_objects(objects)
    present, pool = matched.pairings, matched.objects
    return ProtocolSummary(
        protocol=protocol,
        objects=len(objects),
        pairings={
            p: {
                k: Rate.pooled([m.pairings[p].rates[k] for m in pool])
                for k in ("fce", "gcr", "gsr")
            }
            for p in present
        },
        distinct_singles={p: sum(m.pairings[p].distinct_singles for m in pool) for p in present},
        agreement=LabelAgreement.of(objects),
        aucs=predictor_aucs(objects, predictors),
        aucs_given_stable=predictor_aucs(objects, predictors, stable_only=True),
        seconds=sum(m.seconds for m in objects),
        matched=tuple(matched.names),
        excluded=matched.excluded,
    )
