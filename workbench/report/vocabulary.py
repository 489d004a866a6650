"""How the report names and orders the cases: labels from the catalogue, one fallback rule.

An external variant (``package.module:Factory``) that the catalogue does not list is named by
its key, and sorts after the thesis's variants.
"""

from __future__ import annotations

import pandas as pd

from workbench.reference.catalogue import REFERENCES, VARIANTS, thesis_variants


def variant_label(key: str) -> str:
    """The catalogue's label of controller variant ``key``; its key if the catalogue does not
    list it."""
    v = VARIANTS.get(key)
    return v.label if v is not None else key


def reference_label(name: str) -> str:
    """The catalogue's label of reference ``name`` (``"1 Hz"``); its name if unknown."""
    r = REFERENCES.get(name)
    return r.label if r is not None else name


def sort_cases(frame: pd.DataFrame) -> pd.DataFrame:
    """Rows of ``frame`` (``controller``, ``reference`` columns) in the report's order: the
    thesis's variants in Table 6.1's order, then every other variant by key; references by
    name within a variant."""
    thesis = list(thesis_variants())
    others = sorted(set(frame["controller"]) - set(thesis))
    order = {k: i for i, k in enumerate([*thesis, *others])}
    return (
        frame.assign(_c=frame["controller"].map(order), _r=frame["reference"])
        .sort_values(["_c", "_r"])
        .drop(columns=["_c", "_r"])
        .reset_index(drop=True)
    )


__all__ = ["reference_label", "sort_cases", "variant_label"]
