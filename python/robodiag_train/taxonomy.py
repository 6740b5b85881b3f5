"""The bundle's ``taxonomy``: each class's component and severity, from the labels of its windows.

A label may name its component (``"component": "outer_race"`` in the label's ``extra``, or a top-level
``component`` key); otherwise its ``fault`` names it: ``normal`` -> ``normal``, ``inner`` -> ``inner_race``,
``outer`` -> ``outer_race``, ``ball`` -> ``ball``, ``cage`` -> ``cage``, anything else is its own component.
The severity is the label's ``diameter_in`` (as ``"0.007 in"``) or ``extra.severity``. The engine reads the
taxonomy for component-level verdicts and for the physics evidence (crates/models ``Taxonomy``).
"""

from __future__ import annotations

FAULT_COMPONENTS = {
    "normal": "normal",
    "healthy": "normal",
    "inner": "inner_race",
    "outer": "outer_race",
    "ball": "ball",
    "roller": "ball",
    "cage": "cage",
}


def component_of(label: dict) -> str:
    extra = label.get("extra") or {}
    if label.get("component"):
        return str(label["component"])
    if extra.get("component"):
        return str(extra["component"])
    fault = str(label.get("fault") or label.get("class") or "")
    return FAULT_COMPONENTS.get(fault, fault)


def severity_of(label: dict):
    extra = label.get("extra") or {}
    if label.get("diameter_in") is not None:
        return f"{label['diameter_in']} in"
    if extra.get("severity"):
        return str(extra["severity"])
    return None


def taxonomy(rows, classes) -> dict | None:
    """``{class: {"component": ..., "severity": ...}}`` from the first labelled row of each class, or
    ``None`` when some class has no label to say (the bundle then has no taxonomy)."""
    out: dict = {}
    for row in rows:
        label = row.get("label")
        if not isinstance(label, dict):
            continue
        cls = label.get("class")
        if cls in classes and cls not in out:
            entry = {"component": component_of(label)}
            sev = severity_of(label)
            if sev is not None:
                entry["severity"] = sev
            out[cls] = entry
    if any(c not in out for c in classes):
        return None
    return out
