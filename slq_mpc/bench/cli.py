"""``slq-mpc bench <name>``: dispatch to the benchmark modules."""
from __future__ import annotations

import importlib
import sys

BENCHES = {
    'scaling': 'slq_mpc.bench.scaling',
    'table1': 'slq_mpc.bench.table1',
    'peers': 'slq_mpc.bench.peers',
    'replan': 'slq_mpc.bench.replan',
    'estimator': 'slq_mpc.bench.estimator',
    'realtime': 'slq_mpc.bench.realtime',
    'network': 'slq_mpc.bench.network',
}


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in BENCHES:
        print(f'usage: slq-mpc bench {{{"|".join(BENCHES)}}} [--json PATH] ...', file=sys.stderr)
        return 2
    return int(importlib.import_module(BENCHES[argv[0]]).main(argv[1:]) or 0)
