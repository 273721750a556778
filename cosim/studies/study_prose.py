"""The sentences of docs/results.md (and docs/metrics.md's energy residual) that state something about the data.

Each block is made by :mod:`cosim.studies.claims` generators from the models' tables, so that every maximum, trend, sign
and comparison it names carries its claim, which ``tests/study`` checks against the committed tables. The text
around the numbers is data (:data:`TEXT`). The tables are given per model (:data:`MODELS`): ``"paper"`` (the
paper's model, results/study/tables.json) and, where its tables exist, ``"reactive"`` (the reactive plant,
results/study_reactive/tables.json, the same shape); every claim's place starts with the model's key, so
:func:`cosim.studies.claims.check` re-reads them from the same dict of models.
"""

from __future__ import annotations

import json
from dataclasses import fields

from . import claims as C
from .claims import Phrase, fill, number, sentences
from .study import NEAR_Y, PARAMETER_STUDIES, REACTIVE, REPO, SPEEDS

#: The models whose tables the report compares, by key: (name in the text, committed tables).
MODELS = {
    "paper": ("the paper's model", REPO / "results" / "study" / "tables.json"),
    "reactive": ("the reactive plant", REPO / "results" / "study_reactive" / "tables.json"),
}
#: The paper's findings per parameter study that a curve of the model can be checked against: the gain value
#: of its maximum, of its minimum, or its trend (Section 4.3).
PAPER_FINDINGS = {
    "K1": {"argmax": 5.0, "argmin": 25.0},
    "K2": {"argmax": 16.0},
    "H1": {"trend": "rises"},
    "H2": {"argmax": 9.0},
    "Kv1": {"trend": "falls"},
    "Kv2": {"argmax": 0.1},
}
#: The paper's numbers the side-by-side table compares (Section 4): (experiment, flow and speed, the paper's
#: value, the model's number as (place in a model's tables, scale), unit, reason key of :data:`TEXT`).
PAPER_NUMBERS = (
    ("efficiency, PM [%]", "steady 0.5", 28.6, ("shipped", "steady 0.5", "PM", "efficiency_printed_pct"), 1, "level"),
    ("efficiency, VMM [%]", "steady 0.5", 32.0, ("shipped", "steady 0.5", "VMM", "efficiency_printed_pct"), 1, "level"),
    ("efficiency, PM [%]", "karman 0.4", 36.0, ("shipped", "karman 0.4", "PM", "efficiency_printed_pct"), 1, "level"),
    ("efficiency, VMM [%]", "karman 0.4", 47.0, ("shipped", "karman 0.4", "VMM", "efficiency_printed_pct"), 1, "level"),
    ("efficiency, PM [%]", "karman 0.5", 33.0, ("shipped", "karman 0.5", "PM", "efficiency_printed_pct"), 1, "level"),
    ("efficiency, VMM [%]", "karman 0.5", 40.0, ("shipped", "karman 0.5", "VMM", "efficiency_printed_pct"), 1, "level"),
    (
        "VMM - PM, eta+ [points]",
        "steady 0.4",
        1.0,
        ("shipped", "steady 0.4", "judge", "d_efficiency_positive"),
        100,
        "gap",
    ),
    (
        "VMM - PM, eta+ [points]",
        "steady 0.5",
        3.4,
        ("shipped", "steady 0.5", "judge", "d_efficiency_positive"),
        100,
        "gap",
    ),
    (
        "VMM - PM, eta+ [points]",
        "karman 0.4",
        11.0,
        ("shipped", "karman 0.4", "judge", "d_efficiency_positive"),
        100,
        "gap",
    ),
    (
        "VMM - PM, eta+ [points]",
        "karman 0.5",
        7.0,
        ("shipped", "karman 0.5", "judge", "d_efficiency_positive"),
        100,
        "gap",
    ),
    ("joint-1 lag [deg]", "steady 0.4", 30.0, ("shipped", "steady 0.4", "PM", "phase_lag_joint1_deg"), 1, "lag"),
    ("joint-1 lag [deg]", "karman 0.4", 38.0, ("shipped", "karman 0.4", "PM", "phase_lag_joint1_deg"), 1, "lag"),
)
#: Within this factor of the paper's value (and of its sign) a model's number agrees (:func:`.claims.agrees`).
AGREE_FACTOR = 1.5
#: A curve whose values span at most this many efficiency points is called flat, not given a trend.
FLAT_POINTS = 0.02
#: The verdicts of the rule, in the order the text counts them.
VERDICTS = ("VMM better", "PM better", "no difference", "speed not held", "course not held")
FLOW_NAMES = {"steady": "still water", "karman": "the street"}
KIND_NAMES = {"shipped": "Table 2's gains", "tuned": "each tuned over its own gains"}

#: The report's text around the numbers (``str.format`` templates; the fields are generated phrases).
TEXT = {
    "headline": "**In {model}, VMM is better by the rule in {vmm} of {n} comparisons, PM in {pm}** ({same} no "
    "difference, {held} with the speed not held{course}). The threshold of (a) is the half-step change of P+\\* in "
    "still water ({rel} % of P+\\*, the largest over the key still-water runs) and the larger phase spread in the "
    "street.",
    "comparison": "- {what}, {flow} at {v} m/s: P+\\* {pm} W (PM) against {vmm} W (VMM), VMM needs {d} W {less}, "
    "{above} the threshold of (a) ({thr} W), so (a) {a} for VMM and {a_pm} for PM; η+ {eta_pm} % (PM) against "
    "{eta_vmm} % (VMM) (VMM {deta} points), so (b) {b}.{near} The speed is {held} (speed error PM {err_pm} %, "
    "VMM {err_vmm} %): {verdict}.",
    "near": " Within 1 cm of the shipped position: {cells}, so (c) {c}.",
    "near_cell": "at {y} m PM - VMM {d} W, {above} the spread {s} W",
    "equal": "- Equal mean stiffness: per flow and set speed the mean P+\\* saving of VMM over its unclamped twins "
    "is {mean} %, the largest single saving per flow and speed {largest} %, and the largest η+ gain {eta} points "
    "(the equal-stiffness table).",
    "street": "Over the street's positions, PM's phase-mean P+\\* at 0.4 m/s {trend4}; at 0.5 m/s it {trend5}. "
    "PM - VMM exceeds the larger phase spread at {n4} of {m4} positions at 0.4 m/s{at4} and at {n5} of {m5} at "
    "0.5 m/s{at5} (`street.png`).",
    "study": "- **{name} (Fig. {fig})**: the paper: {paper}. The model's η+ (over every value; `*` in the table: "
    "speed not held) {curves}. {agreement}",
    "curve": "{case}: {trend}, largest where the speed is held at {peak}",
    "curve, none held": "{case}: {trend}; the speed is held at no value",
    "flat": "flat {within} points",
    "agree_argmax": "The paper's maximum at {axis} = {at} is the model's in {n} curves.",
    "agree_argmin": "Its minimum at {axis} = {at} is the model's in {n}.",
    "agree_trend": "The paper's trend ({way}) is the model's over every value in {n} curves.",
    "overshoot": "From rest the overshoot is {pm} % for PM over every K2 in still water, {vmm} % for VMM where "
    "H2 = 9 is below K2, and {clamp} % where it is not (the bracket of Eq. 24 clamps); the paper's large "
    "overshoot at large K2 is not seen.",
    "convergence": "Every number changes by less than 1 % at half the step: at most {largest} %, {eff} % for the "
    "efficiencies, {power} % for P+ and {speed} % for the mean speed.",
    "not converged": "Not every number meets the 1 % bar: at half the step {over} of {n} numbers of the key runs "
    "change by 1 % or more, at most {largest} %, {eff} % for the efficiencies, {power} % for P+ and {speed} % for "
    "the mean speed (the convergence table names the runs).",
    "budget": "The power budget says it: nearly all the joint work is dissipated by the normal drag of the tail "
    "plate (Table 1's A2 = {A2} m², Table 2's C2 = {C2}, swept sideways at up to 1 rad of tail angle; {tail} % "
    "in the table), {body} % by the body plate, and {head} % by the head's drag, the only part that buys forward "
    "speed.",
    "extremes": "The parameter studies' extremes that the sentences above describe (per curve the peak where the "
    "speed is held and the largest and the smallest η+ over every value: {n} runs) move at half the step by at "
    "most {eta} % in η+, {power} % in P+\\* and {speed} % in the mean speed; {over} of their {n2} values of η+ "
    "and P+\\* change by 1 % or more, against the rule's bar of 1 % (tables.json, convergence_extremes).",
    "extremes list": " Those runs, with the change of η+ and of P+\\* at half the step: {listed}.",
    "extreme item": "{who} ({eta} %, {power} %)",
    "wake budget": "Over the compared runs the net joint work goes to the wake ({wake_loss} %), the tail plate's "
    "drag ({tail_plate_loss} %), the body plate's ({body_plate_loss} %), the head's drag along its axis "
    "({head_drag_loss} %) and across it ({head_lateral_loss} %): the budget table gives each run.",
    "tuned step": "The verdict does not move: at 2.5 ms the tuned pair in still water differs by at most {rel} % of "
    "P+\\* ({deta} efficiency points), and the still-water threshold of (a), the largest half-step change of P+\\* "
    "over the key runs, is {thr} %.",
    "eq11": "Eq. 11's ∫ thrust × speed then also exceeds mean thrust × mean speed by a factor of {ratio} (the "
    "rows 'efficiency, positive power' and 'mean thrust x mean speed / P+' of the compared runs' tables).",
    "residual": "`residual` = 1 − that sum, the integrator's energy error. Over the study's {n} segments "
    "(results/study/tables.json, `energy_residual`) it is at most {steady} in still water and {karman} in the "
    "street where the stiffness bracket of Eq. 24 cannot clamp, and up to {clamp} in the runs whose bracket can "
    "clamp (VMM with H ≥ K: the stiffness kinks at zero), where {above} of {n_clamp} segments exceed 1e-5.",
    "side head": "| experiment | flow, v* [m/s] | paper |{models}\n|---|---|---|{rule}",
    "side model": " {model} | agrees? | measured |",
    "level": "tail plate {tail} % of the joint work",
    "gap": "(a) {a}, (b) {b}: {verdict}",
    "lag": "tail beat {f} Hz through d(s)",
    "servo": "The measured VMM-PM differences are of that size: over the {n} still-water runs with a PM twin of "
    "the same K1, K2 and a bracket that cannot clamp, VMM's P+\\* saving is {rest} % where K2 > 4 and {soft} % "
    "at the softest tail (K2 = 4, where the tracking error is largest). The spindle's e is odd and averages to "
    "zero over a beat, so the mean stiffness is PM's (the mean-stiffness table: mean k over M_max K from "
    "{ratio}): VMM is PM plus a zero-mean modulation of a stiff spring.",
    "motion": "On the tuning grid, PM's P+\\* at 0.5 m/s in still water (K2 = 16) {trend}.",
    "property": "Nowhere does VMM gain 0.5 efficiency points at equal mean stiffness: {most} points at most over "
    "the flows and set speeds, {steady} in still water.",
    "verdict per model": "- {model}: VMM better in {vmm}, PM better in {pm}, no difference in {same}, speed not "
    "held in {held}, course not held in {course} of {n} comparisons.",
}


def load_models() -> dict[str, dict]:
    """The committed tables of every model of :data:`MODELS` that has them, by key."""
    return {k: json.loads(path.read_text(encoding="utf-8")) for k, (_, path) in MODELS.items() if path.is_file()}


def _judged(models: dict, m: str) -> list[tuple]:
    """The places of the judged comparisons of model ``m``: (kind, case)."""
    return [(k, key) for k in ("shipped", "tuned") for key, cell in models[m][k].items() if cell.get("judge")]


def _verdict_counts(models: dict, m: str) -> dict[str, Phrase]:
    refs = tuple((m, k, key, "judge", "verdict") for k, key in _judged(models, m))
    return {
        "n": str(len(refs)),
        **{w: C.tally(models, refs, v) for w, v in zip(("vmm", "pm", "same", "held", "course"), VERDICTS, strict=True)},
    }


def headline(models: dict, m: str = "paper") -> Phrase:
    """The verdict's first sentence for one model."""
    counts = _verdict_counts(models, m)
    course = counts.pop("course")  # named only where a comparison can fail on it (the free head)
    counts["course"] = Phrase(f", {course.text} with the course not held" if course.text != "0" else "", course.claims)
    return sentences(
        fill(
            TEXT["headline"],
            model=MODELS[m][0],
            rel=number(models, (m, "steady_threshold_rel"), "{:.2f}", 100),
            **counts,
        )
    )


def _near(models: dict, m: str, kind: str, key: str) -> Phrase:
    """Criterion (c) in the street: the difference against the spread at each position within 1 cm."""
    v = key.split()[1]
    if kind == "tuned":
        places = [(m, "tuned", key, "street", f"{y:g}") for y in NEAR_Y]
    else:
        rows = models[m]["street"][v]
        places = [(m, "street", v, i) for i, r in enumerate(rows) if any(abs(r["y_centre"] - y) < 1e-9 for y in NEAR_Y)]
    cells = [
        fill(
            TEXT["near_cell"],
            y=number(models, p + ("y_centre",), "{:+.2f}"),
            d=number(models, p + ("dP_plus_star",), "{:+.2f}"),
            above=C.compare(models, p + ("dP_plus_star",), p + ("spread",), ("within", "above")),
            s=number(models, p + ("spread",), "{:.2f}"),
        )
        for p in places
    ]
    joined = Phrase("; ".join(c.text for c in cells), tuple(x for c in cells for x in c.claims))
    return fill(TEXT["near"], cells=joined, c=C.flag(models, (m, kind, key, "judge", "c"), ("fails", "holds")))


def comparison(models: dict, m: str, kind: str, key: str) -> Phrase:
    """One bullet of the verdict: the numbers of one judged comparison and what the rule makes of them."""
    cell, j = (m, kind, key), (m, kind, key, "judge")
    flow, v = key.split()
    d = models[m][kind][key]["judge"]["dP_plus_star"]
    if flow == "karman":  # every number the phase mean at the shipped position, as the judge's difference is
        at = cell + ("street",) + (("-0.15",) if kind == "tuned" else ())
        err_pm, err_vmm, scale = at + ("PM", "speed_error"), at + ("VMM", "speed_error"), 100
    else:
        at = cell
        err_pm, err_vmm, scale = cell + ("PM", "speed_error_pct"), cell + ("VMM", "speed_error_pct"), 1
    return sentences(
        fill(
            TEXT["comparison"],
            what=KIND_NAMES[kind].capitalize(),
            flow=FLOW_NAMES[flow],
            v=v,
            pm=number(models, at + ("PM", "P_plus_star"), "{:.2f}"),
            vmm=number(models, at + ("VMM", "P_plus_star"), "{:.2f}"),
            d=number(models, j + ("dP_plus_star",), "{:.2f}", -1 if d < 0 else 1),
            less=C.sign_word(models, j + ("dP_plus_star",), ("more", "as much", "less")),
            above=C.compare(models, j + ("dP_plus_star",), j + ("threshold",), ("within", "above")),
            thr=number(models, j + ("threshold",), "{:.2f}"),
            a=C.flag(models, j + ("a",), ("fails", "holds")),
            eta_vmm=number(models, at + ("VMM", "efficiency_positive"), "{:.3f}", 100),
            eta_pm=number(models, at + ("PM", "efficiency_positive"), "{:.3f}", 100),
            deta=number(models, j + ("d_efficiency_positive",), "{:+.3f}", 100),
            a_pm=C.flag(models, j + ("a_pm",), ("fails", "holds")),
            b=_both_fail(models, j),
            near=_near(models, m, kind, key) if flow == "karman" else "",
            held=C.flag(models, j + ("held",), ("not held", "held")),
            err_pm=number(models, err_pm, "{:+.2f}", scale),
            err_vmm=number(models, err_vmm, "{:+.2f}", scale),
            verdict=_verdict(models, j),
        )
    )


def _both_fail(models: dict, j: tuple) -> Phrase:
    """Criterion (b) for both controllers: "fails" only if it fails for each."""
    b, b_pm = C.flag(models, j + ("b",), ("fails", "holds")), C.flag(models, j + ("b_pm",), ("fails", "holds"))
    who = [w for w, f in (("VMM", b), ("PM", b_pm)) if f.text == "holds"]
    return Phrase(f"holds for {' and '.join(who)}" if who else "fails for both", b.claims + b_pm.claims)


def _verdict(models: dict, j: tuple) -> Phrase:
    value = C.get(models, j + ("verdict",))
    return Phrase(str(value), (C.Claim("equals", value, (j + ("verdict",),)),))


def equal_stiffness(models: dict, m: str = "paper") -> Phrase:
    """The equal-mean-stiffness bullet: spans over flows and set speeds of the summary."""
    keys = list(models[m]["equal_stiffness_summary"])
    s = {
        name: C.Series("case", (), tuple((m, "equal_stiffness_summary", k, name) for k in keys), scale=100)
        for name in ("mean_gain_rel", "largest_gain_rel", "max_d_eta")
    }
    return sentences(
        fill(
            TEXT["equal"],
            mean=C.span(models, s["mean_gain_rel"], "{:+.2f}", " to "),
            largest=C.span(models, s["largest_gain_rel"], "{:+.2f}", " to "),
            eta=C.span(models, s["max_d_eta"], "{:+.3f}", " to "),
        )
    )


def verdict_text(models: dict, m: str = "paper") -> Phrase:
    """The verdict's sentences below its table: the headline, one bullet per comparison, equal stiffness."""
    bullets = [comparison(models, m, kind, key) for kind, key in _judged(models, m)]
    bullets = sentences(*bullets, equal_stiffness(models, m), sep="\n")
    return sentences(headline(models, m), bullets, sep="\n\n")


def street_text(models: dict, m: str = "paper") -> Phrase:
    """How the street's position moves P+* and where the controllers differ by more than the spread."""
    parts = {}
    for v in ("0.4", "0.5"):
        rows = models[m]["street"][v]
        s = C.rows_series((m, "street", v), len(rows), ("y_centre",), ("PM", "P_plus_star"), "y_centre")
        parts[f"trend{v[-1]}"] = C.trend(models, s, "{:.2f}", " W")
        cmp = [
            C.compare(models, (m, "street", v, i, "dP_plus_star"), (m, "street", v, i, "spread"), ("in", "out"))
            for i in range(len(rows))
        ]
        out = [f"{r['y_centre']:+.2f}" for r, c in zip(rows, cmp, strict=True) if c.text == "out"]
        claims = tuple(x for c in cmp for x in c.claims)
        parts[f"n{v[-1]}"] = Phrase(str(len(out)), claims)
        parts[f"m{v[-1]}"] = str(len(rows))
        parts[f"at{v[-1]}"] = f" ({', '.join(out)} m)" if out else ""
    return sentences(fill(TEXT["street"], **parts))


def _curve_phrase(models: dict, m: str, name: str, ckey: str) -> tuple[Phrase, C.Series, C.Series]:
    c = models[m]["parameter_studies"][name]["curves"][ckey]
    ref = (m, "parameter_studies", name, "curves", ckey)
    every = C.curve(ref, name, len(c["values"]), held_only=False)
    held = C.curve(ref, name, len(c["values"]))
    peak = C.extremum(models, held, "max", unit=" %") if any(c["held"]) else None
    flat = C.within(models, every, 2)
    if float(flat.text.split()[-1]) <= FLAT_POINTS:  # a curve flat to the printed digits has no trend to name
        shape = fill(TEXT["flat"], within=flat)
    else:
        shape = C.trend(models, every, unit=" %", decimals=3)
    # a sentence of its own, so that a failing claim names the curve
    made = (
        fill(TEXT["curve"], case=ckey, trend=shape, peak=peak)
        if peak
        else fill(TEXT["curve, none held"], case=ckey, trend=shape)
    )
    return sentences(made), every, held


def _agreement(models: dict, name: str, curves: list[tuple[C.Series, C.Series]]) -> Phrase:
    """How many curves show the paper's finding: its maximum or minimum among the runs that hold the speed, its
    trend over every value (to the printed digits)."""
    out = []
    for what, at in PAPER_FINDINGS[name].items():
        if what == "trend":
            n = C.shows(models, [every for every, _ in curves], "trend", at, 3)
            out.append(fill(TEXT["agree_trend"], way=at, n=n))
        else:
            n = C.shows(models, [held for _, held in curves], what, at)
            out.append(fill(TEXT[f"agree_{what}"], axis=name, at=f"{at:g}", n=n))
    return sentences(*out)


def study_text(models: dict, name: str, m: str = "paper") -> Phrase:
    """One parameter study against the paper's finding."""
    cell = models[m]["parameter_studies"][name]
    made = [_curve_phrase(models, m, name, ckey) for ckey in cell["curves"]]
    curves = Phrase("; ".join(p.text for p, _, _ in made), tuple(x for p, _, _ in made for x in p.claims))
    agreement = _agreement(models, name, [(e, h) for _, e, h in made])
    bullet = fill(TEXT["study"], name=name, fig=cell["figure"], paper=cell["paper"], curves=curves, agreement=agreement)
    with_pm = all(f"steady {v:g} PM" in cell["curves"] for v in SPEEDS)  # the reactive plant's studies vary VMM alone
    return sentences(bullet, overshoot(models, m)) if name == "K2" and with_pm else sentences(bullet)


def overshoot(models: dict, m: str = "paper") -> Phrase:
    """The K2 study's overshoot from rest, where the bracket clamps and where it does not."""
    curves = models[m]["parameter_studies"]["K2"]["curves"]

    def series(ckey: str, keep) -> C.Series:
        c = curves[ckey]
        idx = [i for i, x in enumerate(c["values"]) if keep(x)]
        return C.Series(
            "K2", (), tuple((m, "parameter_studies", "K2", "curves", ckey, "overshoot_pct", i) for i in idx)
        )

    pm = [series(f"steady {v:g} PM", lambda x: True) for v in SPEEDS]
    vmm = [series(f"steady {v:g} VMM", lambda x: x > 9) for v in SPEEDS]
    clamp = [series(f"steady {v:g} VMM", lambda x: x <= 9) for v in SPEEDS]

    def joined(group: list[C.Series]) -> C.Series:
        return C.Series("K2", (), tuple(r for s in group for r in s.y))

    return fill(
        TEXT["overshoot"],
        pm=C.span(models, joined(pm), "{:.1f}"),
        vmm=C.span(models, joined(vmm), "{:.1f}"),
        clamp=C.span(models, joined(clamp), "{:.0f}"),
    )


def studies_text(models: dict, m: str = "paper") -> Phrase:
    """Every parameter study against the paper, one bullet each."""
    return sentences(*(study_text(models, name, m) for name in PARAMETER_STUDIES), sep="\n")


def convergence_text(models: dict, m: str = "paper") -> Phrase:
    """The half-step check in one sentence: the largest changes over the key runs."""
    rows = models[m]["convergence"]

    def biggest(keys: tuple[str, ...]) -> Phrase:
        refs = tuple((m, "convergence", i, "change", k) for i, r in enumerate(rows) for k in keys if k in r["change"])
        return C.extreme(models, C.Series("run", (), refs, scale=100, absolute=True), "max", "{:.2f}")

    eff = ("efficiency_printed", "efficiency_positive", "efficiency_mean_product_positive", "eta_tow")
    phrases = {
        "largest": biggest(tuple(rows[0]["change"]) if rows else ()),
        "eff": biggest(eff),
        "power": biggest(("P_plus",)),
        "speed": biggest(("mean_speed",)),
    }
    every = tuple((m, "convergence", i, "change", k) for i, r in enumerate(rows) for k in r["change"])
    over = C.count(models, C.Series("number", (), every, scale=100, absolute=True), "1 or more")
    if over.text == "0":
        return sentences(fill(TEXT["convergence"], **phrases))
    return sentences(fill(TEXT["not converged"], over=over, n=str(len(every)), **phrases))


#: Table 2's gains and the shipped torque scales: an extreme's varied gain is the one that differs.
_TABLE2 = REACTIVE.table2


def extremes_text(models: dict, m: str = "paper") -> Phrase:
    """The parameter studies' extremes at half the step: how much their eta+ and P+* move, and how many by 1 % or
    more."""
    rows = models[m]["convergence_extremes"]

    def refs(keys: tuple[str, ...]) -> tuple:
        return tuple(
            (m, "convergence_extremes", i, "change", k) for i, r in enumerate(rows) for k in keys if k in r["change"]
        )

    def series(keys: tuple[str, ...]) -> C.Series:
        return C.Series("run", (), refs(keys), scale=100, absolute=True)

    items = []
    for i, r in enumerate(rows):
        ch = r["change"]
        if max(abs(ch.get("efficiency_positive", 0.0)), abs(ch.get("P_plus_star", 0.0))) < 0.01:
            continue
        varied = ", ".join(f"{k} = {v:g}" for k, v in r["gains"].items() if v != _TABLE2.get(k, v)) or "Table 2"
        ref = (m, "convergence_extremes", i, "change")
        items.append(
            fill(
                TEXT["extreme item"],
                who=f"{r['variant']} {FLOW_NAMES[r['flow']]} at {r['v_star']:g} m/s, {varied}",
                eta=number(models, ref + ("efficiency_positive",), "{:+.1f}", 100),
                power=number(models, ref + ("P_plus_star",), "{:+.1f}", 100),
            )
        )
    listed = Phrase("; ".join(x.text for x in items), tuple(c for x in items for c in x.claims))
    return sentences(
        fill(
            TEXT["extremes"] + (TEXT["extremes list"] if items else ""),
            listed=listed,
            n=str(len(rows)),
            n2=str(len(refs(("efficiency_positive", "P_plus_star")))),
            eta=C.extreme(models, series(("efficiency_positive",)), "max", "{:.2f}"),
            power=C.extreme(models, series(("P_plus_star",)), "max", "{:.2f}"),
            speed=C.extreme(models, series(("mean_speed",)), "max", "{:.2f}"),
            over=C.count(models, series(("efficiency_positive", "P_plus_star")), "1 or more"),
        )
    )


def _plant_default(name: str) -> str:
    from fmus.plant.model import FishPlantParameters

    return f"{next(f.default for f in fields(FishPlantParameters) if f.name == name):g}"


def budget_text(models: dict, m: str = "paper") -> Phrase:
    """Where the joint work goes: the spans of the budget's shares over the compared runs."""
    return sentences(
        fill(
            TEXT["budget"],
            A2=_plant_default("A2"),
            C2=_plant_default("C2"),
            tail=_share(models, m, "tail_plate_loss"),
            body=_share(models, m, "body_plate_loss"),
            head=_share(models, m, "head_drag_loss"),
        )
    )


def _share(models: dict, m: str, key: str) -> Phrase:
    """The span over the compared runs of one share of the net joint work in the power budget [%]."""
    rows = models[m]["budget"]
    return C.span(
        models, C.Series("run", (), tuple((m, "budget", i, key) for i in range(len(rows))), scale=100), "{:.0f}"
    )


def wake_budget_text(models: dict, m: str = "reactive") -> Phrase:
    """Where the joint work goes on a plant with a wake: the spans of every loss's share over the compared runs."""
    keys = ("wake_loss", "tail_plate_loss", "body_plate_loss", "head_drag_loss", "head_lateral_loss")
    return sentences(fill(TEXT["wake budget"], **{k: _share(models, m, k) for k in keys}))


def tuned_step_text(models: dict, m: str = "paper") -> Phrase:
    """The tuned still-water pair at the step it is compared at: its difference and the threshold of (a)."""
    keys = [k for k, c in models[m]["tuned"].items() if k.startswith("steady") and c.get("judge")]
    j = tuple((m, "tuned", k, "judge") for k in keys)
    rel = C.Series(
        "case",
        (),
        tuple(r + ("dP_plus_star",) for r in j),
        scale=100,
        absolute=True,
        over=tuple((m, "tuned", k, "PM", "P_plus_star") for k in keys),
    )
    deta = C.Series("case", (), tuple(r + ("d_efficiency_positive",) for r in j), scale=100, absolute=True)
    return sentences(
        fill(
            TEXT["tuned step"],
            rel=C.extreme(models, rel, "max", "{:.2f}"),
            deta=C.extreme(models, deta, "max", "{:.3f}"),
            thr=number(models, (m, "steady_threshold_rel"), "{:.2f}", 100),
        )
    )


def eq11_text(models: dict, m: str = "paper") -> Phrase:
    """Eq. 11's useful work against mean thrust x mean speed, both over the positive joint work, over every
    compared run (shipped and tuned)."""
    runs = [
        (k, key, v) for k in ("shipped", "tuned") for key, c in models[m][k].items() for v in ("PM", "VMM") if c.get(v)
    ]
    s = C.Series(
        "run",
        (),
        tuple((m, k, key, v, "efficiency_positive_pct") for k, key, v in runs),
        over=tuple((m, k, key, v, "efficiency_mean_product_pct") for k, key, v in runs),
    )
    return sentences(fill(TEXT["eq11"], ratio=C.span(models, s, "{:.2f}", " to ")))


def residual_text(models: dict, m: str = "paper") -> Phrase:
    """docs/metrics.md's energy-residual statement: what the study's segments measure."""
    e = (m, "energy_residual")
    cells = models[m]["energy_residual"]
    clamp = [k for k in cells if k.endswith("clamping")]
    largest = C.Series("segments", (), tuple(e + (k, "largest") for k in clamp))
    above = C.Series("segments", (), tuple(e + (k, "above_1e-5") for k in clamp))
    return sentences(
        fill(
            TEXT["residual"],
            n=str(sum(c["segments"] for c in cells.values())),
            steady=number(models, e + ("steady unclamped", "largest"), "{:.1e}"),
            karman=number(models, e + ("karman unclamped", "largest"), "{:.1e}"),
            clamp=C.extreme(models, largest, "max", "{:.1e}"),
            above=C.total(models, above, "{:.0f}"),
            n_clamp=str(sum(cells[k]["segments"] for k in clamp)),
        )
    )


def servo_text(models: dict, m: str = "paper") -> Phrase:
    """The equal-stiffness pairs in still water, softest tail apart, and the VMM runs' mean stiffness."""
    pairs = models[m]["equal_stiffness"]
    steady = [i for i, p in enumerate(pairs) if p["flow"] == "steady"]

    def saving(keep) -> C.Series:
        idx = [i for i in steady if keep(pairs[i]["gains"]["K2"])]
        return C.Series("pair", (), tuple((m, "equal_stiffness", i, "dP_plus_star_rel") for i in idx), scale=100)

    stiff = models[m].get("mean_stiffness") or []
    refs = tuple(
        (m, "mean_stiffness", i, k)
        for i, r in enumerate(stiff)
        if r["variant"] == "VMM"
        for k in ("k1_over_pm", "k2_over_pm")
    )
    return sentences(
        fill(
            TEXT["servo"],
            n=str(len(steady)),
            rest=C.span(models, saving(lambda k2: k2 != 4), "{:+.1f}", " to "),
            soft=C.span(models, saving(lambda k2: k2 == 4), "{:+.1f}", " to "),
            ratio=C.span(models, C.Series("run", (), refs), "{:.4f}", " to "),
        )
    )


def motion_text(models: dict, m: str = "paper") -> Phrase:
    """PM's P+* over K1 on the tuning grid (still water, 0.5 m/s, K2 = 16)."""
    grid = models[m]["tuning_grid"]
    idx = [
        i
        for i, r in enumerate(grid)
        if r["variant"] == "PM" and r["flow"] == "steady" and abs(r["v_star"] - 0.5) < 1e-9 and r["gains"]["K2"] == 16
    ]
    s = C.Series(
        "K1",
        tuple((m, "tuning_grid", i, "gains", "K1") for i in idx),
        tuple((m, "tuning_grid", i, "P_plus_star") for i in idx),
    )
    return sentences(fill(TEXT["motion"], trend=C.trend(models, s, "{:.1f}", " W", decimals=1)))


def property_text(models: dict, m: str = "paper") -> Phrase:
    """The largest eta+ gain of VMM at equal mean stiffness, everywhere and in still water."""
    summary = models[m]["equal_stiffness_summary"]

    def most(keep) -> Phrase:
        refs = tuple((m, "equal_stiffness_summary", k, "max_d_eta") for k in summary if keep(k))
        return C.extreme(models, C.Series("case", (), refs, scale=100), "max", "{:.2f}")

    return sentences(fill(TEXT["property"], most=most(lambda k: True), steady=most(lambda k: k.startswith("steady"))))


def _reason(models: dict, m: str, key: str, ref: tuple) -> Phrase:
    """The measured reason of a side-by-side row (:data:`PAPER_NUMBERS`), from model ``m``'s tables."""
    case = ref[1]
    if key == "level":
        rows = models[m]["budget"]
        idx = [i for i, b in enumerate(rows) if b["kind"] == "shipped" and b["case"] == case]
        s = C.Series("run", (), tuple((m, "budget", i, "tail_plate_loss") for i in idx), scale=100)
        return fill(TEXT["level"], tail=C.span(models, s, "{:.1f}"))
    if key == "gap":
        j = (m, "shipped", case, "judge")
        return fill(
            TEXT["gap"], a=C.flag(models, j + ("a",)), b=C.flag(models, j + ("b",)), verdict=_verdict(models, j)
        )
    return fill(TEXT["lag"], f=number(models, (m, "shipped", case, "PM", "mean_frequency"), "{:.2f}"))


def side_by_side(models: dict) -> Phrase:
    """Per experiment: the paper's number, each model's (whose tables hold it), agree or not, and why."""
    names = [m for m in MODELS if m in models]
    head = TEXT["side head"].format(
        models="".join(TEXT["side model"].format(model=MODELS[m][0]) for m in names), rule="---|---|---|" * len(names)
    )
    rows = []
    for what, case, paper, ref, scale, reason in PAPER_NUMBERS:
        spec = "{:+.3f}" if reason == "gap" else "{:.3f}" if reason == "level" else "{:.1f}"
        parts = [Phrase(what), Phrase(case), Phrase(f"{paper:g}")]
        for m in names:
            parts.append(number(models, (m,) + ref, spec, scale))
            parts.append(C.agreement(models, (m,) + ref, paper, scale, AGREE_FACTOR))
            parts.append(_reason(models, m, reason, ref))
        row = Phrase("| " + " | ".join(p.text for p in parts) + " |", tuple(c for p in parts for c in p.claims))
        rows.append(sentences(row))  # a row is the sentence its claims are made in
    return sentences(Phrase(head), *rows, sep="\n")


def verdicts(models: dict) -> Phrase:
    """The verdict of each model by the rule, one bullet each."""
    return sentences(
        *(
            fill(TEXT["verdict per model"], model=MODELS[m][0].capitalize(), **_verdict_counts(models, m))
            for m in MODELS
            if m in models
        ),
        sep="\n",
    )


#: The generated blocks by marker name, each a function of the models' tables.
BLOCKS = {
    "verdict": verdict_text,
    "verdicts per model": verdicts,
    "side by side": side_by_side,
    "street": street_text,
    "studies": studies_text,
    "convergence": convergence_text,
    "budget": budget_text,
    "servo": servo_text,
    "motion": motion_text,
    "property": property_text,
    "eq11": eq11_text,
    "tuned step": tuned_step_text,
    "energy residual": residual_text,
    "extremes": extremes_text,
    # docs/results_reactive.md: the same sentences from the reactive plant's tables
    "reactive extremes": lambda models: extremes_text(models, "reactive"),
    "reactive verdict": lambda models: verdict_text(models, "reactive"),
    "reactive street": lambda models: street_text(models, "reactive"),
    "reactive convergence": lambda models: convergence_text(models, "reactive"),
    "reactive studies": lambda models: studies_text(models, "reactive"),
    "reactive budget": wake_budget_text,
}


def prose(tables: dict, others: dict[str, dict] | None = None) -> dict[str, Phrase]:
    """Every generated text block of the report by its marker's name, from the paper model's ``tables`` and
    ``others`` (further models' tables by key of :data:`MODELS`). A block whose numbers the tables lack (a reduced
    run holds one value of every axis) is left out: writing it into a page then fails, naming the block."""
    models = {"paper": tables, **(others or {})}
    out = {}
    for name, make in BLOCKS.items():
        try:
            out[name] = make(models)
        except (KeyError, IndexError, TypeError, ValueError):
            continue
    return out


def all_claims(tables: dict, others: dict[str, dict] | None = None) -> list[C.Claim]:
    """The claims of every generated block, for :func:`.claims.check` against ``{"paper": tables, ...}``."""
    return [c for p in prose(tables, others).values() for c in p.claims]
