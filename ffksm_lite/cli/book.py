"""The book's verbs: ``reproduce`` (execute every chapter at a profile into a run folder; the main
job of ``./dev book``), ``book`` (build the HTML book from a run folder, offline) and ``pages``
(publish a run's results and regenerate every generated block of the README and the book's pages).

No chapter explains it; the book's command-line page lists every option.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ffksm_lite.cli.verbs import Verb, positive_int

__all__ = ["VERBS"]


def _reproduce_arguments(p: argparse.ArgumentParser) -> None:
    from ffksm_lite.book.profiles import PROFILES

    p.add_argument("--profile", choices=tuple(PROFILES), default="book", help="scale of every chapter (default book)")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/<profile>)")
    p.add_argument(
        "--only", nargs="*", default=None, help="run only chapters whose name starts with one of these, e.g. 01 02 (default: all)"
    )
    p.add_argument("--force", action="store_true", help="re-run chapters whose inputs and code are unchanged (default: skipped)")
    p.add_argument(
        "--jobs",
        type=positive_int,
        default=None,
        help="lanes: chapters run at once, each with cores / JOBS threads, a chapter once the chapters it reads are done "
        "(default 2 on two cores or more, else 1; 1 runs them one after another)",
    )
    p.add_argument(
        "--no-html",
        action="store_true",
        help="do not build the HTML book (book/_build/html) after a successful run (default: build it)",
    )


def _reproduce(args, configs) -> int:
    from ffksm_lite.book.reproduce import default_jobs, run_book

    out = args.out or Path("runs") / args.profile
    jobs = default_jobs() if args.jobs is None else args.jobs
    summary = run_book(args.profile, out, only=args.only, force=args.force, jobs=jobs)
    for n in summary["notebooks"]:
        missed = f"; targets missed: {', '.join(n['targets_missed'])}" if n.get("targets_missed") else ""
        print(
            f"{n['notebook']}: {'ran' if n.get('ran_now') else 'unchanged, skipped'}, {n['seconds']:.0f} s, "
            f"{n.get('floors_asserted', 0)} floors held, {n.get('targets_met', 0)} of {n.get('targets_checked', 0)} targets met, "
            f"{n.get('checks_passed', 0)} of {n.get('checks', 0)} checks passed{missed}"
        )
    if summary["failure"]:
        failed = summary["failure"]["notebook"]
        kept = [n["notebook"] for n in summary["notebooks"]]
        print(
            f"FAILED {failed}:\n{summary['failure']['error']}\n"
            f"{'the chapters before it are kept (' + ', '.join(kept) + '); ' if kept else ''}"
            f"fix it and run the same command again: it resumes at {failed}",
            file=sys.stderr,
        )
    print(f"{summary['wall_seconds'] / 60:.1f} min in {jobs} lane{'s' if jobs > 1 else ''}; summary: {out / 'summary.json'}")
    if summary["ok"] and not args.no_html:
        from ffksm_lite.book.htmlbook import build_html_book

        build = build_html_book(out)
        print(
            f"HTML book: {build.out_dir / 'index.html'}"
            + (f" (not executed: {', '.join(build.missing)})" if build.missing else "")
        )
    return 0 if summary["ok"] else 1


def _book_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--run", type=Path, default=None, help="run folder (default: the one under runs/ with the newest summary.json)"
    )
    p.add_argument("--out", type=Path, default=None, help="output folder (default book/_build/html)")


def _book(args, configs) -> int:
    from ffksm_lite.book.htmlbook import build_html_book, latest_run

    run = args.run or latest_run()
    build = build_html_book(run, args.out)
    print(
        f"{build.out_dir}: {len(build.pages)} pages, {len(build.figures)} figures from {run}"
        + (f"; not executed in that run: {', '.join(build.missing)}" if build.missing else "")
    )
    print(f"open {build.out_dir / 'index.html'}")
    return 0


def _pages_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="RUN",
        help="first record this run folder's results as the book's (book/results/<profile>/; default: keep the recorded ones)",
    )
    p.add_argument(
        "--check",
        action="store_true",
        help="write nothing: list the files whose generated blocks differ, exit 1 if any (default: write)",
    )


def _pages(args, configs) -> int:
    from ffksm_lite.book.pages import record_run, update
    from ffksm_lite.cli.reference import generated_blocks

    if args.record is not None:
        print(f"recorded {args.record} in {record_run(args.record)}")
    changed = update(check=args.check, blocks=generated_blocks(configs["parser"]))
    for path in changed:
        print(f"{'differs' if args.check else 'regenerated'}: {path}")
    if not changed:
        print("every generated block is current")
    return 1 if args.check and changed else 0


VERBS = (
    Verb(
        "reproduce",
        "execute the book's chapters at a profile",
        "Runs every chapter in notebooks/ with papermill into a run folder (executed .ipynb with figures, datasets, "
        "metrics, summary.json); a chapter whose code cells, profile, imported package modules, shipped data and the "
        "chapters it reads are unchanged since its last successful run there is skipped (content hashes in state.json; "
        "new prose is copied in without re-running); stops at the first failing chapter and shows its failing cell.",
        _reproduce,
        _reproduce_arguments,
        interrupted="chapters that finished are kept, run the same command again to resume at the next one",
        out="folder",
    ),
    Verb(
        "book",
        "build the HTML book from a run folder's executed chapters (offline)",
        "Writes book/_build/html: the introduction, one page per chapter (book/toc.yml order) with its figures, the "
        "book's own pages and the results table of the run. Nothing is downloaded.",
        _book,
        _book_arguments,
        out="folder",
    ),
    Verb(
        "pages",
        "regenerate the README's and the book's pages' generated blocks from the recorded results",
        "Every measured figure of README.md and book/*.md sits in a generated block (<!-- NAME:begin --> ... "
        "<!-- NAME:end -->): the headline, the two commands' times, the results table, the measurements, this command "
        "line's reference and the package's layout. With --record RUN, the run's metrics, summary and the README's figure "
        "are first recorded as the book's (book/results/<profile>/).",
        _pages,
        _pages_arguments,
    ),
)
