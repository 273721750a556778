"""cosim.studies.claims: each generator's sentence states what hand-made tables hold, and its claim fails once they
change so that the sentence no longer follows."""

from __future__ import annotations

import copy

from cosim.studies import claims as C

#: A curve with a peak at x = 3 that rises, then falls; and one number pair.
TABLES = {
    "curve": {"values": [1.0, 2.0, 3.0, 4.0], "y": [0.010, 0.020, 0.030, 0.025], "held": [True, True, True, False]},
    "pair": {"diff": -0.5, "spread": 0.2},
}
CURVE = C.curve(("curve",), "K", 4, measure="y")
ALL = C.curve(("curve",), "K", 4, measure="y", held_only=False)


def test_extremum_names_the_valid_peak_and_fails_when_it_moves():
    p = C.extremum(TABLES, CURVE, "max")
    assert p.text == "K = 3 (3.000)"
    assert C.check(p.claims, TABLES) == []
    t = copy.deepcopy(TABLES)
    t["curve"]["y"][1], t["curve"]["y"][2] = t["curve"]["y"][2], t["curve"]["y"][1]
    assert any("argmax: at K = 3, the tables' is at 2" in m for m in C.check(p.claims, t))
    assert C.extremum(TABLES, CURVE, "min").text == "K = 1 (1.000)"


def test_trend_says_where_it_breaks():
    assert C.trend(TABLES, CURVE).text == "rises with K from 1.000 at K = 1 to 3.000 at K = 3"
    p = C.trend(TABLES, ALL)
    broken = "is not monotonic in K: it rises from 1.000 at K = 1 to 3.000 at K = 3, then falls to 2.500 at K = 4"
    assert p.text == broken
    t = copy.deepcopy(TABLES)
    t["curve"]["y"][3] = 0.04
    assert C.check(p.claims, t) and not C.check(p.claims, TABLES)


def test_sign_compare_within_count():
    s = C.sign_word(TABLES, ("pair", "diff"))
    c = C.compare(TABLES, ("pair", "diff"), ("pair", "spread"))
    w = C.within(TABLES, CURVE, 2)
    n = C.count(TABLES, CURVE, "positive")
    assert (s.text, c.text, w.text, n.text) == ("less", "above", "within 2.00", "3")
    claims = s.claims + c.claims + w.claims + n.claims
    assert C.check(claims, TABLES) == []
    t = copy.deepcopy(TABLES)
    t["pair"]["diff"] = 0.1
    t["curve"]["y"][0] = -0.01
    assert [m.split(": ")[1] for m in C.check(claims, t)] == ["sign", "exceeds", "within", "count"]


def test_fill_and_sentences_name_the_sentence_of_a_failing_claim():
    p = C.sentences(C.fill("The peak is at {at}.", at=C.extremum(TABLES, CURVE)), C.fill("No claim here."))
    assert p.text == "The peak is at K = 3 (3.000). No claim here."
    t = copy.deepcopy(TABLES)
    t["curve"]["y"][2] = 0.031
    assert C.check(p.claims, t) == ["'The peak is at K = 3 (3.000).': quote: quotes 3.000, the tables give 3.100"]


def test_shows_counts_the_curves_with_a_finding_and_fails_when_one_changes():
    p = C.shows(TABLES, [CURVE, ALL], "argmax", 3.0)
    assert p.text == "2 of 2" and C.check(p.claims, TABLES) == []
    assert C.shows(TABLES, [CURVE, ALL], "trend", "rises").text == "1 of 2"
    t = copy.deepcopy(TABLES)
    t["curve"]["y"][3] = 0.05  # the peak moves to 4 on the curve of every point only
    assert [m.split(": ")[1] for m in C.check(p.claims, t)] == ["finding"]


def test_a_series_over_a_divisor_is_the_ratio():
    t = {"a": [2.0, 3.0], "b": [1.0, 2.0]}
    s = C.Series("run", (), (("a", 0), ("a", 1)), over=(("b", 0), ("b", 1)))
    p = C.span(t, s, "{:.2f}", " to ")
    assert p.text == "1.50 to 2.00" and C.check(p.claims, t) == []
    t["b"][1] = 1.0
    assert C.check(p.claims, t)
