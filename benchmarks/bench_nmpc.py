"""Benchmark: NMPC solve time (SQP, RTI vs SciPy SLSQP), the SQP's QPs on ProxQP cold/warm
and optional backends, real-time factor, horizon scaling and a profile, in one process.
A thin wrapper around ``biped5 bench`` (biped5.studies.bench).

Run: python benchmarks/bench_nmpc.py [n_states] [--quick] [--json PATH] [--qp daqp piqp]
"""

import sys

from biped5.cli import main

if __name__ == "__main__":
    args = sys.argv[1:]
    if args and args[0].isdigit():  # the old positional form: number of states
        args = ["--states", args[0], *args[1:]]
    sys.exit(main(["bench", *args]))
