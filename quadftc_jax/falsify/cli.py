"""The ``quadftc falsify`` subcommand: its flags and what it prints."""

from __future__ import annotations

import os
import signal
import sys

from quadftc_jax.falsify.names import METHODS


def add_parser(sub):
    f = sub.add_parser("falsify", help="worst-case search of a campaign file's box (gradient, CMA-ES, random), "
                                       "or the fault-tolerance envelope (--envelope)",
                       description="Searches the [vary] box of a campaign file for the run with the smallest "
                                   "requirement margin (gradient descent through the simulator, CMA-ES and random "
                                   "search at one budget of simulated runs): report.md / report.json, curves.png and "
                                   "each controller's counterexample.toml, a `quadftc simulate` config of its worst "
                                   "run. --envelope: per fault channel the smallest severity that breaks a "
                                   "requirement.",
                       epilog="examples:\n  quadftc falsify faults_mc --controller anftsmc --budget 1024\n"
                              "  quadftc falsify faults_mc --envelope --budget 32")
    f.add_argument("config", help="campaign TOML, a file or a shipped config's name, whose [vary] continuous "
                                  "quantities are the search box")
    f.add_argument("--controller", metavar="C", help="search this controller only, a name or a spec (mypkg.pid:PID, "
                                                     "./pid.py:PID) (default: the file's)")
    f.add_argument("--vehicle", metavar="NAME|FILE", help="airframe: a library name or a TOML file holding a "
                   "[vehicle] table (replaces the file's)")
    f.add_argument("--budget", type=int, help="simulated runs per method and controller ([falsify] budget, 512)")
    f.add_argument("--method", choices=(*METHODS, "all"), help="default all; with --envelope: the inner search")
    f.add_argument("--starts", type=int, help="gradient starts flown together (default 8)")
    f.add_argument("--out", help="results folder (default results/falsify_<name>, results/envelope_<name>)")
    f.add_argument("--resume", action="store_true", help="finish an interrupted run in --out (same config)")
    f.add_argument("--envelope", action="store_true",
                   help="per fault channel (and motor) the smallest severity some onset / kind / load breaks")
    f.add_argument("--quiet", action="store_true", help="no progress lines")
    return f


def main(args) -> int:
    from quadftc_jax.campaign.spec import from_dict
    from quadftc_jax.falsify import envelope, run
    from quadftc_jax.formats.config import read_toml
    from quadftc_jax.formats.limits import check_out
    from quadftc_jax.formats.schema.vehicle import table as vehicle_table

    def term(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, term)
    from quadftc_jax.loop.check import check_flight

    vehicle = None if args.vehicle is None else vehicle_table(args.vehicle)
    spec = from_dict(read_toml(args.config), controllers=[args.controller] if args.controller else None,
                     root=os.path.dirname(os.path.abspath(args.config)), vehicle=vehicle)
    for c in spec.controllers:  # a plug-in's laws traced once on 2 runs: one line naming what fails
        check_flight(c, spec.params(), spec.base_scenario(), spec.sim)
    name = spec.name
    out = args.out if args.out is not None else os.path.join("results", f"{'envelope' if args.envelope else 'falsify'}_"
                                                                         f"{name}")
    check_out(out)
    stream = None if args.quiet else sys.stdout
    flags = {"budget": args.budget, "starts": args.starts}
    if args.envelope:
        flags |= {"envelope_budget": args.budget, "envelope_method": args.method, "budget": None}
    else:
        flags["method"] = args.method
    try:
        if args.envelope:
            rep = envelope.envelope(args.config, out, controller=args.controller, flags=flags, resume=args.resume,
                                    stream=stream, vehicle=vehicle)
            print(envelope.table(rep))
            print(f"wrote envelope.json, envelope.md, envelope.png to {out}")
            return 0
        rep = run.search(args.config, out, controller=args.controller, flags=flags, resume=args.resume, stream=stream,
                         vehicle=vehicle)
    except KeyboardInterrupt:
        print(f"quadftc: interrupted; finished steps are kept in {out}: rerun with --resume", file=sys.stderr,
              flush=True)
        os._exit(130)
    for c, cr in rep["controllers"].items():
        best = ", ".join(f"{n} {m['best']:.4g}" for n, m in cr["methods"].items())
        w = cr["worst"]
        again = (f" (re-flown {w['reproduced']:.4g}{'' if w['bit_identical'] else ', NOT bit for bit'}, float64 "
                 f"{w['float64']:.4g}{', FRAGILE' if w['fragile'] else ''})") if "reproduced" in w else ""
        where = os.path.join(out, w["counterexample"]) if w["counterexample"] else f"not written ({w['unwritable']})"
        print(f"{c}: {'VIOLATION' if cr['violation_found'] else 'no violation found'}; best margin by method: {best}; "
              f"worst {w['objective']:.4g}{again} -> {where}")
    print(f"wrote report.json, report.md, curves.png and counterexample configs to {out}")
    return 0
