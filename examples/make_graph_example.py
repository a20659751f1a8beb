"""Write the example folder of the graph task (``srnn_envs/graph/examples/oscillators``, shipped in the package).

    python examples/make_graph_example.py [--out DIR] [--sequences 60] [--length 60] [--seed 0]

Deterministic: the same options write the same bytes. The folder is what ``srnn ... --task graph --data DIR`` and
``gymnasium.make("srnn/GraphSequence-v0", data=DIR)`` read (see the README section "Your own st-graph" and
:mod:`srnn_envs.graph.synthetic` for the scene).
"""

from __future__ import annotations

import argparse

from srnn_envs.graph.synthetic import EXAMPLE_DIR, write_example


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(EXAMPLE_DIR), help=f"output folder (default {EXAMPLE_DIR})")
    p.add_argument("--sequences", type=int, default=60, help="number of sequences (default 60: 40 train, 8 val, 12 test)")
    p.add_argument("--length", type=int, default=60, help="frames per sequence (default 60)")
    p.add_argument("--seed", type=int, default=0, help="seed of the generator (default 0)")
    args = p.parse_args()
    splits = (40, 8, 12) if args.sequences == 60 else None  # other counts: the loader's seeded 80/10/10 split
    out = write_example(args.out, args.sequences, args.length, args.seed, splits)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
