"""Argparse wiring of ``tactbench eval``, ``tactbench regress`` and ``tactbench methods``.

``add_commands(subparsers)`` adds the three subcommands; each sets ``func`` to a handler
``handler(args) -> int`` (the exit status). User errors raise TactbenchError.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path
from typing import Any

from tactbench.errors import TactbenchError
from tactbench.executor import ExecutorConfig, add_executor_arguments
from tactbench.outputs import remove_stale_temporaries, writable_folder

METRIC_CHOICES = ("emd", "chamfer_l2", "chamfer_l1", "fscore")


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``eval``, ``regress`` and ``methods`` subcommands."""
    p = subparsers.add_parser(
        "eval", help="reconstruct every object with each method and score it",
        description="Reconstruct each object of a dataset with each method from its first K "
        "touches, score it (EMD, Chamfer, F-score; TouchSDF protocol) and write per-object "
        "results, tables and a figure. Rerunning resumes.")
    p.add_argument("--data", required=True, help="dataset file from `tactbench generate`")
    p.add_argument("--method", default=None,
                   help="comma-separated method names, or 'all' (default: all installed; see "
                   "`tactbench methods`)")
    p.add_argument("--touches", default="20", help="touches per object: a number or 'all'")
    p.add_argument("--profile", default="cpu-fast", help="method profile (cpu-fast | paper)")
    p.add_argument("--jobs", type=int, default=1,
                   help="parallel worker processes (local Ray instance: its CPUs)")
    add_executor_arguments(p)
    p.add_argument("--out", default="results", help="results folder")
    p.add_argument("--seed", type=int, default=0, help="base seed of the methods")
    p.add_argument("--ablate", action="append", default=[], metavar="touches=20,40,all",
                   help="also evaluate these settings and write the ablation table")
    p.add_argument("--objects", default=None, help="comma-separated subset of object ids")
    p.add_argument("--perception", default="oracle",
                   help="how touches become geometry: oracle (the simulator's exact maps), "
                   "unet or mlp-poisson (from the tactile images), or KIND:PATH (your weights)")
    p.add_argument("--points", type=int, default=2048, help="surface samples per mesh")
    p.add_argument("--tau", type=float, default=0.01, help="F-score threshold (normalised)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a method config field, e.g. stage1.optimiser.steps=300, "
                        "guidance.sds.guidance_scale=3, guidance.sds=paper (a preset); "
                        "repeatable")
    p.add_argument("--guidance", default=None,
                   help="touchanything: the guidance backend, prior | sd | none (shorthand "
                        "for --set guidance.backend=...; with sd and --profile cpu-fast also "
                        "guidance.sds=cpu-fast, Stable Diffusion's CPU schedule)")
    p.add_argument("--sd-model", default=None, help="touchanything: local Stable Diffusion "
                   "folder (shorthand for --set guidance.sd_model=DIR)")
    p.add_argument("--policy", default=None,
                   help="choose each object's touches online with an active-touch policy "
                   "(farthest | random | uncertainty | oracle, the last a ceiling that reads the "
                   "ground truth; see docs/active.md) instead of reading the stored ones")
    p.add_argument("--touches-out", default=None,
                   help="with --policy: the dataset the chosen touches are written to (default "
                   "OUT/touches/POLICY-tK.h5); `tactbench eval --data` on it re-evaluates them")
    p.add_argument("--stage-meshes", action="store_true",
                   help="also write each earlier stage's mesh (touchanything: "
                        "<object>.stage1.ply beside the final <object>.ply)")
    p.add_argument("--no-figure", action="store_true", help="skip the figure")
    p.add_argument("--quiet", action="store_true", help="no per-object progress lines")
    p.set_defaults(func=cmd_eval)

    r = subparsers.add_parser(
        "regress", help="compare results with the committed reference numbers",
        description="Compare per-object results with a reference file; exit 1 on any "
        "regression beyond tolerance or any missing, failed or new object. --update rewrites "
        "the reference from the results instead.")
    r.add_argument("--reference", required=True, help="reference JSON (e.g. "
                   "benchmarks/reference/ci.json)")
    r.add_argument("--results", required=True, help="results folder of `tactbench eval`")
    r.add_argument("--update", action="store_true", help="rewrite the reference from results")
    r.add_argument("--touches", default=None, help="with --update: touches setting (default: "
                   "the reference's, else 20)")
    r.add_argument("--profile", default=None, help="with --update: profile (default: the "
                   "reference's, else cpu-fast)")
    r.add_argument("--metric", default=None, choices=METRIC_CHOICES,
                   help="with --update: metric (default: the reference's, else emd)")
    r.add_argument("--method", default=None,
                   help="compare only these methods (comma list), e.g. hull,poisson")
    r.set_defaults(func=cmd_regress)

    m = subparsers.add_parser("methods", help="list the installed reconstruction methods")
    m.set_defaults(func=cmd_methods)


def _names(text: str | None) -> list[str]:
    return [t.strip() for t in (text or "").split(",") if t.strip()]


def parse_ablation(specs: list[str]) -> dict[str, list[str]]:
    """['touches=20,40,all'] -> {'touches': ['20', '40', 'all']}; TactbenchError when bad."""
    out: dict[str, list[str]] = {}
    for spec in specs:
        key, sep, values = spec.partition("=")
        key = key.strip()
        if not sep or not _names(values):
            raise TactbenchError(f"--ablate needs KEY=V1,V2,... (e.g. touches=20,40,all), "
                                 f"got {spec!r}")
        if key != "touches":
            raise TactbenchError(f"--ablate {key!r} is not supported yet; supported: touches")
        out.setdefault(key, []).extend(_names(values))
    return out


def cmd_eval(args: argparse.Namespace) -> int:
    from tactbench.eval import progress, registry, report, runner, tables
    from tactbench.eval.metrics import MetricConfig

    executor = ExecutorConfig(args.executor, args.jobs, args.address)
    if args.points < 1 or not args.tau > 0:
        raise TactbenchError("--points must be >= 1 and --tau > 0")
    methods = list(dict.fromkeys(_names(args.method)))
    if args.method is not None and not methods:
        raise TactbenchError(f"--method {args.method!r} names no method; give e.g. hull,poisson "
                             "or all (`tactbench methods` lists them)")
    if not methods or methods == ["all"]:
        methods, skipped = registry.split_ready(list(registry.installed()), args.profile)
        for line in skipped:
            print(f"note: skipping {line}", file=sys.stderr)
    if not methods:
        raise TactbenchError("no reconstruction methods are installed; `pip install -e .` "
                             "registers the built-in ones")
    main = runner.parse_touches(args.touches)
    touches = [main]
    for value in parse_ablation(args.ablate).get("touches", []):
        t = runner.parse_touches(value)
        if t not in touches:
            touches.append(t)
    metric = MetricConfig(n_points=args.points, fscore_tau=args.tau)
    out = writable_folder(Path(args.out), "--out")
    remove_stale_temporaries(out)
    overrides = _overrides(args.set, args.guidance, args.sd_model, args.profile)
    all_jobs, todo, info = _plan(args, methods, touches, metric, out, overrides)
    log = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    for t in info["short_touches"]:  # shown even with --quiet: it changes what the run means
        print(f"note: some objects have fewer than {t} touches stored; they use all they have "
              "and their results are filed under that number (e.g. t8)", file=sys.stderr)
    log(f"eval: {len(all_jobs)} jobs, {len(all_jobs) - len(todo)} already done, "
        f"{len(todo)} to run with --jobs {args.jobs}"
        + (f" on Ray ({args.address or 'local'})" if args.executor == "ray" else ""))
    finished: list[tuple[str, float]] = []
    waiting = Counter(job.method for job in todo)

    def on_done(job: Any, res: dict) -> None:
        finished.append((job.method, sum(res["runtime_s"].values())))
        waiting[job.method] -= 1
        left = progress.seconds_left(finished, waiting.elements(), args.jobs)
        what = (f"EMD {res['metrics']['emd']:.4f}" if res["status"] == "ok"
                else f"FAILED: {res['failure']}")
        log(f"[{len(finished)}/{len(todo)}] {job.label} t{runner.touches_label(job.touches)} "
            f"{job.object_id}: {what} ({res['runtime_s']['reconstruct']:.1f} s)"
            + (f", about {progress.format_duration(left)} left" if sum(waiting.values()) else ""))

    try:
        runner.execute(progress.interleaved(todo, lambda job: job.method), executor, on_done)
    except KeyboardInterrupt:
        print("interrupted; finished objects are kept, rerun the same command to resume",
              file=sys.stderr)
        return 130
    results = runner.collect(all_jobs)
    df = report.results_frame(results)
    labels = list(dict.fromkeys(runner.touches_label(j.touches) for j in all_jobs))
    columns = [runner.column_label(m, args.perception, args.policy) for m in methods]
    made = report.write_tables(df, out, columns, labels)
    print(tables.to_markdown(made[f"table1_t{labels[0]}_emd"]), end="")
    if len(labels) > 1:
        print()
        print(tables.to_markdown(made["ablation_touches_emd"]), end="")
    n_failed = int((df["status"] != "ok").sum())
    if not args.no_figure:
        from tactbench.dataset import open_dataset

        with open_dataset(args.data) as ds:
            for label in labels:
                sub = [r for r in results if r["touches"] == label]
                firsts = sorted({min(r["object_id"] for r in sub if r["category"] == c)
                                 for c in {r["category"] for r in sub}})
                gts = {oid: ds.read(oid, 0).mesh_world() for oid in firsts}
                png = out / "figures" / f"t{label}.png"
                report.write_figure(sub, gts, png, columns, out)
                log(f"figure: {png}")
    log(f"tables: {out / 'tables'}  ({len(results)} results, {n_failed} failed)")
    return 0


def _plan(args: argparse.Namespace, methods: list[str], touches: list[int | None], metric: Any,
          out: Path, overrides: tuple[tuple[str, str], ...]) -> tuple[list, list, dict]:
    """The run's jobs (:func:`runner.plan`); with ``--policy``, first each touch count's
    touches are chosen online and written to their own dataset, which the jobs then read."""
    from tactbench.eval import runner

    def plan(data: str, ts: list[int | None], policy: str | None = None) -> tuple:
        return runner.plan(data, methods, ts, args.profile, args.seed, str(out), metric,
                           args.perception, _names(args.objects), overrides,
                           args.stage_meshes, policy)

    if args.policy is None:
        if args.touches_out:
            raise TactbenchError("--touches-out is for --policy; add e.g. --policy uncertainty")
        return plan(args.data, touches)
    from tactbench.active.collect import collect_touches

    if None in touches:
        raise TactbenchError("--policy needs a number of touches (e.g. --touches 20), not 'all'")
    # every check of the source and the methods before any touch
    fingerprint = plan(args.data, touches)[2]["fingerprint"]
    all_jobs, todo, info = [], [], {"short_touches": []}
    for t in touches:
        data = out / "touches" / f"{args.policy}-t{t}.h5"
        if args.touches_out:  # several touch counts: one file each, named after it
            given = Path(args.touches_out)
            data = given if len(touches) == 1 else given.with_name(f"{given.stem}-t{t}.h5")
        collect_touches(args.data, args.policy, int(t), data, args.seed, _names(args.objects),
                        args.perception, ExecutorConfig(args.executor, args.jobs, args.address),
                        not args.quiet, fingerprint)
        jobs, left, part = plan(str(data), [t], args.policy)
        all_jobs += jobs
        todo += left
        info["short_touches"] += part["short_touches"]
    return all_jobs, todo, info


def cmd_regress(args: argparse.Namespace) -> int:
    from tactbench.eval import regress, runner

    ref_path = Path(args.reference)
    existing = None
    if args.update and ref_path.exists():
        existing = regress.load_reference(ref_path)
    elif not args.update:
        existing = regress.load_reference(ref_path)
    base = existing or {}
    touches = runner.touches_label(runner.parse_touches(args.touches or base.get("touches", "20")))
    profile = args.profile or base.get("profile", "cpu-fast")
    metric = args.metric or base.get("metric", "emd")
    if not args.update:
        for name, value in (("touches", touches), ("profile", profile), ("metric", metric)):
            if value != str(base.get(name)):
                raise TactbenchError(
                    f"{ref_path} holds {name} {base.get(name)!r}, not {value!r}; drop --{name} "
                    f"to compare, or make a new reference with --update")
    results = regress.load_results(Path(args.results), touches, profile)
    if args.update:
        ref = regress.build_reference(results, metric, touches, profile, base.get("tolerance"))
        regress.write_reference(ref_path, ref)
        n = sum(len(v) for v in ref["entries"].values())
        print(f"wrote {ref_path}: {n} {metric} values of {len(ref['entries'])} methods "
              f"({touches} touches, profile {profile})")
        return 0
    if args.method:
        existing, results = regress.only_methods(existing, results, _names(args.method))
    rows = regress.explain_missing(regress.compare(existing, results), Path(args.results),
                                   touches)
    warn = regress.fingerprint_warning(existing, results)
    if warn:
        print(warn)
    print(regress.format_comparison(rows, existing["metric"]), end="")
    return 1 if any(r.status in regress.FAILING for r in rows) else 0


def cmd_methods(args: argparse.Namespace) -> int:
    from tactbench.eval import registry

    infos = registry.describe_all()
    if not infos:
        print("no methods installed (entry-point group tactbench.methods)")
        return 0
    width = max(len(i.name) for i in infos)
    for i in infos:
        if i.error:
            print(f"{i.name.ljust(width)}  BROKEN: {i.error}")
        else:
            print(f"{i.name.ljust(width)}  {i.summary}  [profiles: {', '.join(i.profiles)}; "
                  f"{i.target}]")
    return 0


def _overrides(items: list[str], guidance: str | None = None, sd_model: str | None = None,
               profile: str = "cpu-fast") -> tuple[tuple[str, str], ...]:
    """``--set KEY=VALUE`` pairs (plus the --guidance/--sd-model shorthands)."""
    pairs = [(k, v) for k, v in (("guidance.backend", guidance),
                                 ("guidance.sd_model", sd_model)) if v]
    if guidance == "sd" and profile == "cpu-fast":
        pairs.append(("guidance.sds", "cpu-fast"))
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise TactbenchError(f"--set {item!r} is not KEY=VALUE; e.g. "
                                 "--set guidance.sd_model=/models/sd")
        pairs.append((key.strip(), value))
    return tuple(pairs)
