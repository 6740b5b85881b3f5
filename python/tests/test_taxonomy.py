"""The bundle's taxonomy comes from the labels, not from parsing class names."""

from robodiag_train.taxonomy import taxonomy


def row(cls, fault, diameter=None, extra=None):
    return {"label": {"class": cls, "fault": fault, "diameter_in": diameter, "extra": extra or {}}}


def test_components_from_faults_and_labels():
    rows = [
        row("normal", "normal"),
        row("inner_0.007", "inner", 0.007),
        row("bad_gear", "gear", extra={"component": "gearbox", "severity": "pitting"}),
        row("outer_0.007", "outer", 0.007),
        {"label": None},
    ]
    t = taxonomy(rows, ["normal", "inner_0.007", "bad_gear", "outer_0.007"])
    assert t == {
        "normal": {"component": "normal"},
        "inner_0.007": {"component": "inner_race", "severity": "0.007 in"},
        "bad_gear": {"component": "gearbox", "severity": "pitting"},
        "outer_0.007": {"component": "outer_race", "severity": "0.007 in"},
    }


def test_a_class_without_a_label_leaves_no_taxonomy():
    assert taxonomy([row("normal", "normal")], ["normal", "ball_0.007"]) is None
