"""Reproduce Fig. 1 of the paper: LLR memory management and sample adjustment in 1-D.

Usage::

    python scripts/fig1.py --out fig1.png [--seed S]

Draws the four panels 2x2 (see :mod:`mbi_cli.llr.illustration`) and prints each panel's RMSE
against the true function and how the kept samples are spread.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from mbi_cli.llr.illustration import fig1_experiment, plot_fig1


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="image file to write (e.g. fig1.png)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--n-stream", type=int, default=1000, help="samples learned")
    parser.add_argument("--n-max", type=int, default=70, help="memory capacity")
    parser.add_argument("--k", type=int, default=5, help="nearest neighbours per fit")
    parser.add_argument("--gamma", type=float, default=0.95, help="relevance forgetting factor")
    parser.add_argument("--noise-std", type=float, default=0.1, help="output noise of (c), (d)")
    args = parser.parse_args(argv)

    result = fig1_experiment(
        seed=args.seed, n_stream=args.n_stream, n_max=args.n_max, k=args.k,
        noise_std=args.noise_std, gamma=args.gamma,
    )  # fmt: skip
    path = plot_fig1(result, args.out)
    print(
        f"seed {result.seed}: {result.n_stream} samples, n_max={result.n_max}, k={result.k}, "
        f"gamma={result.gamma:g}, noise std={result.noise_std:g}"
    )
    print(f"{'panel':<52} {'RMSE':>8} {'kept in x>=0':>13} {'density ratio':>14}")
    for p in result.panels:
        print(
            f"({p.label}) {p.description:<48} {p.rmse:8.4f} {p.nonlinear_fraction:13.2f} "
            f"{p.density_ratio:14.1f}"
        )
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
