"""``slq-mpc report [--check]``: the published results tables, rendered from docs/results.

A results table in README.md or docs/*.md sits between two markers named after its JSON::

    <!-- results:replan -->
    ... generated, do not edit ...
    <!-- /results:replan -->

``NAME.VIEW`` (e.g. ``peers.full``) renders another view of ``NAME.json``.

``slq-mpc report`` replaces each marked block by the table rendered from
``docs/results/<name>.json`` (written by the command in :data:`TABLES`, with its ``meta``
block: commit, command, settings, date, machine), followed by one provenance line.
Timing tables lead with ratios to a baseline measured in the same run; absolute times are
labelled with the machine's CPU model. Without the JSON the block says which command
produces it. ``--check`` changes nothing and exits 1 when a published block differs from
what would be rendered (a hand-edited table, or a JSON newer than its table).

A JSON not in :data:`TABLES` can still be published: it needs a ``table`` entry
``{"columns": [...], "rows": [[...], ...]}`` (cells as they should print) and its meta block.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from slq_mpc.bench.report_tables import TABLES, TableSpec, provenance, render_generic
from slq_mpc.bench.results import source_root
from slq_mpc.errors import SlqError

__all__ = ['MARKER_RE', 'META_KEYS', 'ReportError', 'TABLES', 'TableSpec', 'load_result',
           'main', 'marker_names', 'provenance', 'published_files', 'render_block',
           'render_text', 'report']

#: a marked block: ``<!-- results:NAME -->`` newline ... ``<!-- /results:NAME -->``
MARKER_RE = re.compile(r'<!-- results:(?P<name>[A-Za-z0-9_-]+(?:\.[A-Za-z0-9_-]+)?) -->\n'
                       r'(?P<body>.*?)'
                       r'<!-- /results:(?P=name) -->', re.S)
#: keys every meta block has (slq_mpc.bench.common.run_metadata)
META_KEYS = ('git', 'command', 'settings', 'date_utc', 'machine')


class ReportError(SlqError):
    """A results JSON or a marked block that cannot be rendered; names the file."""


# ----------------------------------------------------------------------------- loading
def load_result(path: Path) -> dict:
    """A results JSON, refused (ReportError) without a complete ``meta`` block."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError) as exc:
        raise ReportError(f'{path}: cannot read results JSON: {exc}') from exc
    meta = data.get('meta') if isinstance(data, dict) else None
    if not isinstance(meta, dict):
        raise ReportError(f'{path}: no meta block (commit, command, settings, date, machine); '
                          'results are published only from the JSON a benchmark writes')
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        raise ReportError(f'{path}: meta block lacks {", ".join(missing)}')
    return data


def render_block(name: str, results: Path) -> str:
    """The text between the markers of table ``name`` (``NAME`` or ``NAME.VIEW``; no leading
    or trailing newline)."""
    stem, _, view = name.partition('.')
    spec = TABLES.get(stem)
    if spec is not None and view and view not in spec.views:
        raise ReportError(f'results table {name!r}: {stem} has no view {view!r} (views: '
                          f'{", ".join(spec.views) or "none"})')
    path = Path(results) / f'{stem}.json'
    if not path.is_file():
        if spec is None:
            raise ReportError(f'results table {name!r}: no {path} and no known command writes '
                              f'it (known tables: {", ".join(TABLES)})')
        return f'Not yet measured: run `{spec.command}` (writes docs/results/{stem}.json).'
    data = load_result(path)
    if spec is None and 'table' not in data:
        raise ReportError(f'{path}: no renderer for {name!r} and no "table" entry')
    if spec is None:
        render = render_generic
    else:
        render = spec.views[view] if view else spec.render
    try:
        body = render(data)
    except (KeyError, TypeError, IndexError, ValueError) as exc:
        raise ReportError(f'{path}: cannot render table {name!r}: missing or bad field '
                          f'{exc}') from exc
    return '\n'.join(body + ['', provenance(data['meta'])])


def render_text(text: str, results: Path, where: str = '') -> str:
    """``text`` with every marked block re-rendered from ``results``."""
    def repl(m: re.Match) -> str:
        try:
            block = render_block(m['name'], results)
        except ReportError as exc:
            raise ReportError(f'{where}: {exc}' if where else str(exc)) from exc
        return f'<!-- results:{m["name"]} -->\n{block}\n<!-- /results:{m["name"]} -->'
    return MARKER_RE.sub(repl, text)


def published_files(root: Path) -> list[Path]:
    """README.md and the Markdown pages of docs/ (recursively)."""
    root = Path(root)
    return [p for p in [root / 'README.md', *sorted((root / 'docs').rglob('*.md'))]
            if p.is_file()]


def report(root: Path, results: Path | None = None, check: bool = False) -> list[str]:
    """Render every marked block of ``root``'s README.md and docs/*.md from ``results``
    (default ``root/docs/results``); write the files unless ``check``. Returns the blocks
    that differed, as 'file: name'."""
    root = Path(root)
    results = Path(results) if results is not None else root / 'docs' / 'results'
    changed = []
    for path in published_files(root):
        text = path.read_text(encoding='utf-8')
        rel = path.relative_to(root).as_posix()
        new = render_text(text, results, rel)
        if new == text:
            continue
        old_blocks = {m['name']: m['body'] for m in MARKER_RE.finditer(text)}
        changed += [f'{rel}: {m["name"]}' for m in MARKER_RE.finditer(new)
                    if old_blocks.get(m['name']) != m['body']]
        if not check:
            path.write_text(new, encoding='utf-8')
    return changed


def marker_names(root: Path) -> dict[str, list[str]]:
    """{table name: [files with its markers]} over README.md and docs/."""
    out: dict[str, list[str]] = {}
    for path in published_files(root):
        for m in MARKER_RE.finditer(path.read_text(encoding='utf-8')):
            out.setdefault(m['name'], []).append(path.relative_to(root).as_posix())
    return out


def main(argv: list[str] | None = None) -> int:
    """CLI entry: update (or ``--check``) the published tables."""
    ap = argparse.ArgumentParser(prog='slq-mpc report', description=__doc__.split('\n')[0])
    ap.add_argument('--check', action='store_true',
                    help='change nothing; exit 1 when a published table differs from its JSON')
    ap.add_argument('--root', type=Path, default=None,
                    help='source tree with README.md and docs/ (default: this package\'s)')
    ap.add_argument('--results', type=Path, default=None,
                    help='results directory (default: ROOT/docs/results)')
    args = ap.parse_args(argv)
    root = args.root or source_root() or Path.cwd()
    try:
        changed = report(root, args.results, check=args.check)
    except ReportError as exc:
        print(f'slq-mpc report: {exc}', file=sys.stderr)
        return 2
    results = args.results or root / 'docs' / 'results'
    used = marker_names(root)
    stems = {n.partition('.')[0] for n in used}
    for p in sorted(Path(results).glob('*.json')):
        if p.stem not in stems:
            print(f'slq-mpc report: {p.name} is published nowhere (no <!-- results:{p.stem} '
                  '--> marker)', file=sys.stderr)
    if args.check:
        for c in changed:
            print(f'out of date: {c}', file=sys.stderr)
        if changed:
            print('run `slq-mpc report` to regenerate them', file=sys.stderr)
        return 1 if changed else 0
    for c in changed:
        print(f'updated {c}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
