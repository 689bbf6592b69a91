"""The documentation holds together: every relative link and image of README.md,
CHANGELOG.md and docs/ resolves (file and, for ``#anchor``, heading), every file named in
docs/results/README.md is a known results table, and no tracked file (names included) speaks
of the development process instead of the software."""
import re
import subprocess
from pathlib import Path

import pytest

from slq_mpc.bench import report

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / 'README.md', ROOT / 'CHANGELOG.md', *sorted((ROOT / 'docs').rglob('*.md'))]
LINK_RE = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)\)')

# Development vocabulary, spelt in pieces so that this file does not match itself.
WORDS = re.compile('|'.join([r'sess' + r'ion', r'issue [0-9#]', r'help' + r'ers?\b',
                             r'todo lat' + r'er', r'series \([a-i]\)']), re.I)
# Legitimate uses: a keyword of subprocess.Popen (a new POSIX process group leader), and
# licence text kept verbatim.
ALLOWED = ('start_new_' + 'sess' + 'ion=True',)
VERBATIM = ('config/robots/licenses/',)


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = re.sub(r'[`*_]', '', heading.strip().lower())
    return re.sub(r'[^\w\- ]', '', text).replace(' ', '-')


def _anchors(path: Path) -> set[str]:
    return {_anchor(m[1]) for m in re.finditer(r'^#+ (.+)$', path.read_text(), re.M)}


@pytest.mark.parametrize('page', PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_docs_relative_links_resolve(page):
    text = re.sub(r'```.*?```', '', page.read_text(encoding='utf-8'), flags=re.S)
    bad = []
    for target in LINK_RE.findall(text):
        if re.match(r'[a-z]+:', target):
            continue                                   # http:, https:, mailto:, ws:
        file, _, anchor = target.partition('#')
        dest = (page.parent / file).resolve() if file else page
        if not dest.exists():
            bad.append(f'{target}: no such file')
        elif anchor and dest.suffix == '.md' and anchor not in _anchors(dest):
            bad.append(f'{target}: no heading #{anchor}')
    assert not bad, bad


def test_docs_results_index_lists_every_table():
    text = (ROOT / 'docs' / 'results' / 'README.md').read_text(encoding='utf-8')
    named = set(re.findall(r'`([A-Za-z0-9_]+)\.json`', text))
    published = set(report.TABLES) | {p.stem for p in (ROOT / 'docs' / 'results').glob('*.json')}
    assert named == published, named ^ published


def _tracked() -> list[str]:
    res = subprocess.run(['git', 'ls-files'], cwd=ROOT, capture_output=True, text=True,
                         check=False)
    if res.returncode != 0:
        pytest.skip('not a git checkout')
    return res.stdout.split()


def test_docs_no_development_vocabulary_in_tracked_files():
    bad = []
    for name in _tracked():
        if WORDS.search(name):
            bad.append(f'{name}: file name')
        path = ROOT / name
        if name.startswith(VERBATIM) or not path.is_file():
            continue
        try:
            text = path.read_text(encoding='utf-8')
        except UnicodeDecodeError:
            continue                                   # binary (bags, images)
        for n, line in enumerate(text.splitlines(), 1):
            for a in ALLOWED:
                line = line.replace(a, '')
            if WORDS.search(line):
                bad.append(f'{name}:{n}: {line.strip()[:80]}')
    assert not bad, '\n'.join(bad)
