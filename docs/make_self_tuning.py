"""The figures of docs/self-tuning.md: the adaptation demo (with the NMPC row) and the study
of 20 random changes (payload 1-15 kg, supply 4-8 bar gauge, F_s and F_c ±30 %).

Run: ``PYTHONPATH=$PWD /work/venv/bin/python docs/make_self_tuning.py [--n 20] [--no-nmpc]``
(about 1 minute without the NMPC on an idle machine). Prints both tables in Markdown.
"""

from __future__ import annotations

import argparse

from identification import identify_plant
from mpc.experiments.adaptation import changed_params, run_adaptation_demo, run_adaptation_study
from plant import CylinderParams, PneumaticCylinder


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-nmpc", action="store_true")
    args = ap.parse_args()
    nominal = identify_plant(PneumaticCylinder(CylinderParams()), Ts=0.01, seed=args.seed).step_response
    oracle = identify_plant(PneumaticCylinder(changed_params()), Ts=0.01, seed=args.seed).step_response
    demo = run_adaptation_demo(args.seed, nominal=nominal, oracle=oracle, include_nmpc=not args.no_nmpc)
    print(demo.table().to_markdown())
    st, orc = demo.row("self-tuning"), demo.row("oracle")
    print(f"\nlast pass: self-tuning IAE {st.passes[-1].iae:.1f} vs oracle {orc.passes[-1].iae:.1f} mm·s "
          f"({100 * (st.passes[-1].iae / orc.passes[-1].iae - 1):+.1f} %), overshoot {st.passes[-1].overshoot:.1f} mm")
    study = run_adaptation_study(args.n, args.seed, nominal=nominal)
    print()
    print(study.table().to_markdown())
    r = study.ratios()
    bad = sum(s.u_violations + s.y_violations for s in study.self_tuning)
    print(f"\nIAE ratio self-tuning/fixed after the change: max {r.max():.3f}, median {sorted(r)[len(r) // 2]:.3f}; "
          f"limit violations of the self-tuning DMC: {bad}")


if __name__ == "__main__":
    main()
