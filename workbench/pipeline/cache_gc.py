"""``wb cache gc``: remove cache-store entries by age or count, never breaking a kept one.

An entry is kept when a rule keeps it:

- ``keep_last = N``: the N most recently pushed entries of each stage (pipeline and stage
  name) are kept;
- ``older_than_s = S``: entries pushed less than S seconds ago are kept;
- with both, an entry is kept when either rule keeps it.

Then every kept entry keeps what it was built from: the entries of the same pipeline whose
outputs have the hashes of its inputs. Without them a fresh clone could not reach it (its key
holds the hashes of its inputs, and a non-deterministic input's bytes exist only in the
entry that measured them). So a kept ``metrics`` entry keeps the ``trials`` entry whose
compute times it summarises, whatever its age.

Entries are self-contained directories, so removing one never touches another; a removal is
one rename out of view, then the deletion. Refused entries (a corrupted record) are
removed; entries of an unknown schema version are left alone. Temporary directories of
killed pushes older than an hour are removed too.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field

from .cache_store import CacheStore, StoreRecord


@dataclass
class GcResult:
    """What a collection kept and removed (``removed`` are the records, ``broken`` the keys
    of refused entries)."""

    kept: list[StoreRecord] = field(default_factory=list)
    removed: list[StoreRecord] = field(default_factory=list)
    broken: list[tuple[str, str]] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    leftovers: int = 0


def select_kept(
    records: list[StoreRecord],
    keep_last: int | None = None,
    older_than_s: float | None = None,
    now: float | None = None,
) -> set[str]:
    """Keys kept by the rules and by what the kept entries were built from (module docstring).

    Raises
    ------
    ValueError
        Neither rule is given, or a rule is negative.
    """
    if keep_last is None and older_than_s is None:
        raise ValueError("gc: give --keep-last N and/or --older-than AGE")
    if keep_last is not None and keep_last < 0:
        raise ValueError(f"--keep-last: must be >= 0, got {keep_last}")
    if older_than_s is not None and older_than_s < 0:
        raise ValueError(f"--older-than: must be >= 0, got {older_than_s}")
    now = time.time() if now is None else now
    kept: set[str] = set()
    by_stage: dict[tuple[str, str], list[StoreRecord]] = defaultdict(list)
    for r in records:
        by_stage[(r.pipeline, r.stage)].append(r)
    for group in by_stage.values():
        group.sort(key=lambda r: r.pushed_at, reverse=True)
        for i, r in enumerate(group):
            if keep_last is not None and i < keep_last:
                kept.add(r.key)
            if older_than_s is not None and now - r.pushed_at < older_than_s:
                kept.add(r.key)
    producers: dict[tuple[str, str, str], list[str]] = defaultdict(list)
    for r in records:
        for name, o in r.outputs.items():
            producers[(r.pipeline, name, o.sha256)].append(r.key)
    by_key = {r.key: r for r in records}
    todo = list(kept)
    while todo:
        r = by_key[todo.pop()]
        inputs = r.stage_key.get("inputs", {})
        for name, sha in inputs.items() if isinstance(inputs, dict) else ():
            for k in producers.get((r.pipeline, name, sha), []):
                if k not in kept:
                    kept.add(k)
                    todo.append(k)
    return kept


def collect_garbage(
    store: CacheStore,
    keep_last: int | None = None,
    older_than_s: float | None = None,
    dry_run: bool = False,
    now: float | None = None,
) -> GcResult:
    """Remove the entries :func:`select_kept` does not keep (nothing with ``dry_run``)."""
    records, bad = store.records()
    kept = select_kept(records, keep_last, older_than_s, now)
    res = GcResult()
    for key, why in bad:
        (res.skipped if "schema version" in why else res.broken).append((key, why))
    for r in sorted(records, key=lambda r: (r.pipeline, r.stage, -r.pushed_at)):
        (res.kept if r.key in kept else res.removed).append(r)
    if not dry_run:
        for r in res.removed:
            store.remove(r.key)
        for key, _ in res.broken:
            store.remove(key)
        res.leftovers = store.backend.remove_leftovers()
    return res


def parse_age(text: str) -> float:
    """``"30d"``, ``"12h"``, ``"45m"``, ``"90s"`` or a number of seconds -> seconds.

    Raises
    ------
    ValueError
        ``--older-than: ...`` for anything else.
    """
    units = {"s": 1.0, "m": 60.0, "h": 3600.0, "d": 86400.0, "w": 604800.0}
    t = text.strip().lower()
    scale = units.get(t[-1:], None)
    number = t[:-1] if scale is not None else t
    try:
        value = float(number) * (scale or 1.0)
    except ValueError:
        raise ValueError(
            f"--older-than: {text!r} is not an age (a number with s, m, h, d or w, e.g. 30d)"
        ) from None
    if value < 0 or value != value:
        raise ValueError(f"--older-than: {text!r} must be a non-negative age")
    return value
