"""The lift experiment's page: Table 4.3, label-vs-lift agreement and ROC AUCs per protocol.

Made from the pooled numbers of ``drake_grasp.evaluation.summaries`` (``ProtocolSummary``) and the
pairings' evaluation JSON, one section per lift protocol, then the command lines and the wall
times. Every rate carries its count and 95 % Wilson interval, every AUC its 95 % Hanley-McNeil
interval and class sizes. Table 4.3's rows are pooled over the same objects (those where every
row has lifts, ``drake_grasp.evaluation.summaries.matched_objects``; the caption names the
others), so the ordering line compares matched pools; an ordering of the pairings' GSR is
called resolved only when the intervals do not overlap.
"""

from __future__ import annotations

from dataclasses import dataclass

from drake_grasp.evaluation import Rate
from drake_grasp.evaluation.pairings import PAIRING_TITLES
from drake_grasp.evaluation.summaries import AucEstimate, ProtocolSummary
from drake_grasp.reporting.report_content import auc_text, rate_text
from drake_grasp.reporting.tables import method_table

# The thesis' claim about the pairings' lift success: random < farthest < selected.
GSR_ORDER = ("random", "farthest", "fc_selected")


@dataclass(frozen=True)
class ProtocolSection:
    """One protocol's numbers for the page.

    Attributes:
        summary: the pooled numbers.
        evaluations: pairing -> evaluation JSON (``pairing_evaluations``).
        source: where the protocol came from ("LiftConfig()" or the YAML path).
        wall_seconds: wall time of this protocol's measurements in this run, s.
    """

    summary: ProtocolSummary
    evaluations: dict[str, dict]
    source: str
    wall_seconds: float


def gsr_ordering(summary: ProtocolSummary, order: tuple[str, ...] = GSR_ORDER) -> str:
    """Whether GSR rises along ``order`` and whether each step is resolved (intervals apart),
    over the matched objects (the pools of ``summary.pairings``)."""
    present = [p for p in order if p in summary.pairings]
    rates: list[Rate] = [summary.pairings[p]["gsr"] for p in present]
    if len(rates) < 2 or any(r.value is None for r in rates):
        return "GSR ordering: not enough lifted pairs to compare."
    steps = []
    for (a, ra), (b, rb) in zip(
        zip(present, rates, strict=True), zip(present[1:], rates[1:], strict=True), strict=False
    ):
        if ra.value < rb.value:
            relation = "<" if ra.interval[1] < rb.interval[0] else "< (intervals overlap)"
        elif ra.value > rb.value:
            relation = ">" if ra.interval[0] > rb.interval[1] else "> (intervals overlap)"
        else:
            relation = "="
        steps.append(f"{a} {relation} {b}")
    n = len(summary.matched)
    return (
        f"GSR ordering over the same {n} object{'' if n == 1 else 's'} (thesis: random < "
        "farthest < selected, resolved): " + "; ".join(steps)
    )


def _confusion_lines(summary: ProtocolSummary) -> list[str]:
    a = summary.agreement
    lines = [
        "| force-closure label | held | failed | lift success |",
        "|:---|---:|---:|---:|",
        f"| stable | {a.tp} | {a.fp} | {rate_text(a.success_given_stable.to_dict())} |",
        f"| not stable | {a.fn} | {a.tn} | {rate_text(a.success_given_unstable.to_dict())} |",
        "",
        f"Agreement of the label with the lift: {rate_text(a.agreement.to_dict())} of {a.n} "
        "lifted kept pairs"
        + (f" ({a.invalid} with an invalid pose left out)." if a.invalid else "."),
    ]
    return lines


def _auc_lines(summary: ProtocolSummary) -> list[str]:
    lines = [
        "| predictor | AUC, lifted pairs | AUC, lifted pairs in force closure |",
        "|:---|---:|---:|",
    ]
    for name, auc in summary.aucs.items():
        stable: AucEstimate | None = summary.aucs_given_stable.get(name)
        lines.append(
            f"| {name} | {auc_text(auc.to_dict())} | "
            f"{auc_text(stable.to_dict() if stable else None)} |"
        )
    if not summary.aucs:
        lines.append("| (no stored quality metric) | - | - |")
    lines += ["", "AUC intervals: Hanley & McNeil (1982), 95 %."]
    if "robust_margin" in summary.aucs:
        lines[-1] += (
            " q_volume is Q(G); robust_margin is the files' stored margin (N), its moment "
            "directions counted at each pair's finger span (files built before issue 23 count "
            "them at 1 m; analysis/margin_length_scale.py compares the scales)."
        )
    return lines


def experiment_markdown(
    sections: list[ProtocolSection],
    *,
    title: str,
    commands: list[str],
    settings: str,
    wall_seconds: float,
) -> str:
    """The page: one section per protocol, then the commands and times."""
    lines = [f"# {title}", "", settings, ""]
    for section in sections:
        s = section.summary
        lines += [f"## Protocol `{s.protocol}` ({section.source})", ""]
        present = [p for p in PAIRING_TITLES if p in section.evaluations]
        table = method_table(
            {PAIRING_TITLES[p]: section.evaluations[p] for p in present},
            ("fce", "gsr", "gcr"),
            title="Table 4.3",
            caption=f"{s.objects} object{'' if s.objects == 1 else 's'} measured; the rows "
            f"pooled {s.matched_caption()}. FCE and GCR over the scored pairs, GSR over the "
            "lifted ones.",
            row_header="Generation technique",
        )
        lines += [table.to_markdown(), gsr_ordering(s), ""]
        singles = ", ".join(f"{PAIRING_TITLES[p]} {s.distinct_singles[p]}" for p in present)
        lines += [f"Distinct single-arm grasps in the scored pairs: {singles}.", ""]
        lines += ["### Force-closure label against the lift", "", *_confusion_lines(s), ""]
        lines += ["### ROC AUC for a held lift", "", *_auc_lines(s), ""]
        lines += [
            f"Measured in {s.seconds:.0f} s of measurement time (cached objects count their "
            f"first run); this run {section.wall_seconds:.0f} s wall.",
            "",
        ]
    lines += ["## Commands and times", ""]
    lines += ["```", *commands, "```", "", f"Wall time of the run: {wall_seconds:.0f} s.", ""]
    return "\n".join(lines)
