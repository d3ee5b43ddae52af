"""Regression check of per-object metric numbers against a committed reference.

Reference file (JSON, written only by ``tactbench regress --update`` from a real eval run)::

    {"schema": 1, "metric": "emd", "touches": "20", "profile": "cpu-fast",
     "tolerance": {"relative": 0.05, "absolute": 0.002},
     "rule": "<the rule below, in words>",
     "data_fingerprint": "<dataset settings hash>", "generated": "<time>", "versions": {...},
     "digests": {"<object_id>": "<content digest of the touches evaluated>", ...},
     "entries": {"<method>": {"<object_id>": <reference value>, ...}, ...}}

Tolerance rule (lower is better for EMD/Chamfer; F-score is mirrored): a result REGRESSED when
``new > ref + max(relative * |ref|, absolute)``; it is "improved" (passes, but says the reference
could be updated) when ``new < ref - max(relative * |ref|, absolute)``. Any reference entry that
has no result (MISSING) or whose object failed (FAILED), and any result without a reference entry
(NEW), also fails the check. A result computed on other data than the reference's (its content
digest, ``tactbench.dataset.digest``, differs) is DIFFERENT-DATA: its own failure, since
comparing numbers of other touches says nothing about the method. Exit status 1 on any
failure, 0 otherwise.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from tactbench.errors import TactbenchError
from tactbench.eval.result_files import read_result, result_column, software_versions
from tactbench.eval.tables import METRICS
from tactbench.outputs import atomic_write

REFERENCE_SCHEMA = 1
DEFAULT_TOLERANCE = {"relative": 0.05, "absolute": 0.002}
RULE = ("fail when new > ref + max(relative * |ref|, absolute) (mirrored for higher-is-better "
        "metrics), or when an object is missing, failed, or not in the reference")
DIFFERENT = "DIFFERENT-DATA"
FAILING = ("REGRESSED", "MISSING", "FAILED", "NEW", DIFFERENT)


@dataclass(frozen=True)
class Comparison:
    """One (method, object) line of the comparison."""

    method: str
    object_id: str
    reference: float | None
    result: float | None
    status: str  # ok | improved | REGRESSED | MISSING | FAILED | NEW
    detail: str = ""


def load_results(results_dir: Path, touches: str, profile: str) -> dict[tuple[str, str], dict]:
    """Result dicts under ``<results>/<method>/t<touches>/`` of ``profile``, by (method, id)."""
    if not Path(results_dir).is_dir():
        raise TactbenchError(f"results folder {results_dir} not found; run `tactbench eval "
                             f"--out {results_dir}` first")
    out = {}
    for path in sorted(Path(results_dir).glob(f"*/t{touches}/*.json")):
        res = read_result(path)
        if res is None or "method" not in res or res.get("profile") != profile:
            continue
        out[(result_column(res), res["object_id"])] = res
    return out


def explain_missing(rows: list[Comparison], results_dir: Path, touches: str
                    ) -> list[Comparison]:
    """``rows`` with each MISSING one naming the other touch counts its object has results
    for (a run made with another ``--touches`` is not simply absent)."""
    out = []
    for r in rows:
        if r.status == "MISSING":
            labels = sorted({p.parent.name for p in Path(results_dir).glob(
                f"*/t*/{r.object_id}.json")} - {f"t{touches}"})
            if labels:
                r = replace(r, detail=f"no result at t{touches}; results at {', '.join(labels)}"
                                      f" only: run eval with --touches {touches}")
        out.append(r)
    return out


def load_reference(path: Path) -> dict[str, Any]:
    """Read and check a reference file; TactbenchError on any problem."""
    try:
        ref = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise TactbenchError(f"reference {path} not found; create it from a run with "
                             f"`tactbench regress --update --reference {path}`") from None
    except (OSError, ValueError) as exc:
        raise TactbenchError(f"reference {path} is not readable JSON ({exc}); restore it "
                             f"from git or regenerate it with --update") from None
    ok = (isinstance(ref, dict) and ref.get("schema") == REFERENCE_SCHEMA
          and isinstance(ref.get("entries"), dict) and ref.get("metric") in METRICS
          and all(isinstance(v, dict) for v in ref["entries"].values())
          and isinstance(ref.get("digests", {}), dict))
    if not ok:
        raise TactbenchError(f"reference {path} is not a schema-{REFERENCE_SCHEMA} tactbench "
                             f"reference; restore it from git or regenerate it with --update")
    for method, values in ref["entries"].items():
        for oid, value in values.items():
            number = isinstance(value, int | float) and not isinstance(value, bool)
            if not (number and math.isfinite(value)):
                raise TactbenchError(
                    f"reference {path}: entry {method}/{oid} is {json.dumps(value)}, not a finite "
                    f"number; restore the file from git or regenerate it with --update")
    return ref


def margin(ref: float, tolerance: dict[str, float]) -> float:
    return max(float(tolerance["relative"]) * abs(ref), float(tolerance["absolute"]))


def compare(reference: dict[str, Any], results: dict[tuple[str, str], dict]) -> list[Comparison]:
    """Compare every reference entry and every result (see the module docstring)."""
    metric = reference["metric"]
    lower = METRICS[metric].lower_is_better
    tol = {**DEFAULT_TOLERANCE, **reference.get("tolerance", {})}
    digests = reference.get("digests", {})
    rows = []
    seen = set()
    for method in sorted(reference["entries"]):
        for oid in sorted(reference["entries"][method]):
            ref = float(reference["entries"][method][oid])
            seen.add((method, oid))
            res = results.get((method, oid))
            if res is None:
                rows.append(Comparison(method, oid, ref, None, "MISSING", "no result"))
                continue
            value = (res.get("metrics") or {}).get(metric)
            got = (res.get("data") or {}).get("digest")
            want = digests.get(digest_key(res))
            if want and got and got != want:
                rows.append(Comparison(method, oid, ref, value, DIFFERENT,
                                       f"data digest {got}, reference {want}"))
                continue
            if res.get("status") != "ok" or value is None or not math.isfinite(value):
                rows.append(Comparison(method, oid, ref, None, "FAILED",
                                       str(res.get("failure") or "no value")))
                continue
            worse = (value - ref) if lower else (ref - value)
            m = margin(ref, tol)
            status = "REGRESSED" if worse > m else "improved" if worse < -m else "ok"
            rows.append(Comparison(method, oid, ref, float(value), status))
    for method, oid in sorted(set(results) - seen):
        value = (results[(method, oid)].get("metrics") or {}).get(metric)
        rows.append(Comparison(method, oid, None, value, "NEW",
                               "not in the reference; add it with --update"))
    return rows


def only_methods(reference: dict[str, Any], results: dict[tuple[str, str], dict],
                 methods: list[str]) -> tuple[dict[str, Any], dict[tuple[str, str], dict]]:
    """The reference and results restricted to ``methods`` (``regress --method``)."""
    unknown = [m for m in methods if m not in reference["entries"]]
    if unknown:
        raise TactbenchError(f"--method {unknown[0]}: the reference has no entries for it; it "
                             f"holds {', '.join(sorted(reference['entries']))}")
    entries = {m: v for m, v in reference["entries"].items() if m in methods}
    return ({**reference, "entries": entries},
            {k: v for k, v in results.items() if k[0] in methods})


def format_comparison(rows: list[Comparison], metric: str) -> str:
    """Plain-text table plus a one-line summary."""
    def num(x: float | None) -> str:
        return "-" if x is None else f"{x:.4f}"

    head = ("method", "object", f"ref {metric}", f"new {metric}", "change", "status")
    body = []
    for r in rows:
        change = ""
        if r.reference is not None and r.result is not None:
            change = f"{r.result - r.reference:+.4f}"
            if r.reference:
                change += f" ({100 * (r.result - r.reference) / abs(r.reference):+.1f}%)"
        body.append((r.method, r.object_id, num(r.reference), num(r.result), change,
                     r.status + (f": {r.detail}" if r.detail else "")))
    widths = [max(len(str(x)) for x in col) for col in zip(head, *body, strict=True)]
    lines = ["  ".join(str(x).ljust(w) for x, w in zip(row, widths, strict=True)).rstrip()
             for row in [head, tuple("-" * w for w in widths), *body]]
    n_bad = sum(r.status in FAILING for r in rows)
    n_reg = sum(r.status == "REGRESSED" for r in rows)
    n_mis = sum(r.status in ("MISSING", "FAILED", "NEW") for r in rows)
    lines.append(f"regress: {len(rows) - n_bad} within tolerance, {n_reg} regressed, "
                 f"{n_mis} missing/failed/new")
    different = sorted({r.object_id for r in rows if r.status == DIFFERENT})
    if different:
        lines.append(f"regress: different data for {', '.join(different)}: these results come "
                     "from other touches than the reference's; generate the data with the "
                     "versions in constraints.txt, or update the reference deliberately")
    return "\n".join(lines) + "\n"


def digest_key(result: dict[str, Any]) -> str:
    """Where a result's data digest is kept in a reference: its object id, or ``id+policy``
    for touches an active-touch policy chose (other touches of the same object)."""
    policy = result.get("policy")
    return str(result["object_id"]) + (f"+{policy}" if policy else "")


def build_reference(results: dict[tuple[str, str], dict], metric: str, touches: str,
                    profile: str, tolerance: dict[str, float] | None = None) -> dict[str, Any]:
    """A reference dict from results; TactbenchError if any result failed or none exist."""
    if not results:
        raise TactbenchError(f"no results at {touches} touches with profile {profile!r} to "
                             f"build a reference from; run `tactbench eval` first")
    failed = sorted(f"{m}/{o}" for (m, o), r in results.items() if r.get("status") != "ok")
    if failed:
        raise TactbenchError(f"cannot write a reference with failed objects ({', '.join(failed)});"
                             f" fix the method or the data, then rerun eval")
    entries: dict[str, dict[str, float]] = {}
    digests: dict[str, str] = {}
    prints = set()
    for (m, o), r in sorted(results.items()):
        entries.setdefault(m, {})[o] = float(r["metrics"][metric])
        prints.add((r.get("data") or {}).get("fingerprint"))
        digest, key = (r.get("data") or {}).get("digest"), digest_key(r)
        if digest and digests.setdefault(key, digest) != digest:
            raise TactbenchError(f"results of {key} come from different data (digests "
                                 f"{digests[key]} and {digest}); rerun eval on one dataset")
    return {
        "schema": REFERENCE_SCHEMA, "metric": metric, "touches": touches, "profile": profile,
        "tolerance": dict(tolerance or DEFAULT_TOLERANCE), "rule": RULE,
        "data_fingerprint": sorted(p for p in prints if p)[0] if prints - {None} else None,
        "generated": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "versions": software_versions(),
        "digests": digests, "entries": entries,
    }


def write_reference(path: Path, reference: dict[str, Any]) -> None:
    atomic_write(Path(path), (json.dumps(reference, indent=1, sort_keys=True) + "\n").encode())


def fingerprint_warning(reference: dict[str, Any], results: dict[tuple[str, str], dict]
                        ) -> str | None:
    """A one-line warning when the results come from a dataset with other settings."""
    want = reference.get("data_fingerprint")
    got = {(r.get("data") or {}).get("fingerprint") for r in results.values()}
    if want and got and got != {want}:
        return (f"warning: results come from dataset settings {sorted(map(str, got))} but the "
                f"reference was made from {want}; numbers may not be comparable")
    return None
