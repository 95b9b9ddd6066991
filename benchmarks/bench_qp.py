"""The SQP's QPs on several QP backends, without the rest of ``biped5 bench`` (a script).

Usage: python benchmarks/bench_qp.py [--states N] [--record-duration S] [--qp NAME ...] [--json PATH]

Records a walk, solves N of its states with the default SQP, keeps the QP of every SQP
iteration (``biped5.studies.bench.record_qps``) and replays them on ProxQP cold, ProxQP warm and
each named backend (default: every installed one; DAQP and PIQP come with
``pip install biped5[bench]``). Prints the same table as ``biped5 bench``'s QP section.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

try:
    import biped5  # noqa: F401
except ImportError:  # run from a source checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from biped5.studies import bench  # noqa: E402
from biped5.model import load_model  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--states", type=int, default=30, help="recorded states to solve (default 30)")
    parser.add_argument("--record-duration", type=float, default=3.0, metavar="S", help="walk to record from [s]")
    parser.add_argument("--qp", nargs="+", metavar="NAME", help="backends besides ProxQP (default: all installed)")
    parser.add_argument("--json", type=Path, metavar="PATH", help="write the replay figures as JSON here")
    args = parser.parse_args(argv)
    installed = [name for name, status in bench.known_qp_backends().items() if status == "installed"]
    try:
        names = bench.check_qp_backends(args.qp if args.qp is not None else installed)
    except ValueError as error:
        parser.error(str(error))
    recording = bench.record_states(args.record_duration)
    states = bench.pick_states(recording.states, args.states)
    records = bench.record_qps(load_model(), states)
    replay = bench.replay_qps(records, names)
    print("\n".join(bench.format_qp_replay(replay)))
    if args.json is not None:
        print(f"wrote {bench.write_result(replay, args.json)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
