"""`adsb-bridge fleet` at the paper's scale: does it keep up with real time?

50 UAVs (the paper's fleet set-up, rpi.fleet.scenario), --receivers ground, the SSP window on:
each a simulated vehicle flown by the bridge service over MAVLink on loopback, every ADS-B OUT
squitter rendered on the shared channel at the ground station and decoded by our demodulator.
The sim clock runs at --speedup times the wall clock; whether the machine keeps up shows in
the loop's pass times (it aims at one pass every 50 ms wall), in the bursts that reached the
channel after it had been decoded past them (late), and in the CPU time beside the wall time.

Prints: sim s, wall s, sim/wall, CPU s (user+sys, all threads) and CPU/wall, the loop's 95th
percentile pass and worst overrun, late bursts, RSS at the start and the end of the run and
peak RSS, the squitter decoded share at the ground receiver, the minimum pairwise separation
and the conflicts (closer than PlannerParams.margin_m), UAVs landed.

Run alone: .venv/bin/python benchmarks/fleet_run.py [--uavs 50] [--speedup 1]
[--duration-s S] [--window on|off] [--avoidance on|off] [--seed 1] [--out DIR]
"""

from __future__ import annotations

import argparse
import resource
import sys
from pathlib import Path

from rpi.fleet.run import FleetOptions, FleetRun, Progress, quiet_vehicles, write_outputs
from rpi.fleet.scenario import build_scenario


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--uavs", type=int, default=50)
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--duration-s", type=float, default=None)
    ap.add_argument("--window", default="on", choices=("on", "off"))
    ap.add_argument("--receivers", default="ground", choices=("ground", "onboard", "both"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--avoidance", default="on", choices=("on", "off"))
    ap.add_argument("--out", type=Path, default=None, help="also write report.json here")
    args = ap.parse_args(argv)
    opts = FleetOptions(uavs=args.uavs, seed=args.seed, out_dir=Path("/nonexistent"),
                        receivers=args.receivers, duration_s=args.duration_s,
                        window=args.window, speedup=args.speedup,
                        avoidance=args.avoidance == "on")
    quiet_vehicles()
    scn = build_scenario(opts.uavs, opts.seed)
    run = FleetRun(scn, opts, args.window == "on", Progress())
    rec = run.run()
    st = run.stats
    print()
    print(f"UAVs {args.uavs}, receivers {args.receivers}, window {args.window}, "
          f"speedup {args.speedup:g}")
    print(f"sim {st.sim_s:.1f} s in {st.wall_s:.1f} s wall: sim/wall {st.sim_s / st.wall_s:.3f}")
    print(f"vehicles kept {st.vehicle_time_kept:.3f} of the sim clock (their own sim time "
          f"over the fleet's: 1.000 = the machine kept up)")
    print(f"CPU {st.cpu_s:.1f} s (user+sys), {st.cpu_s / st.wall_s:.2f} cores on average")
    print(f"loop pass p95 {st.pass_p95_s * 1000:.0f} ms (aim 50 ms), worst overrun "
          f"{st.behind_s:.2f} s; late bursts {st.late_bursts} of {st.bursts}; channel decoded "
          f"at most {st.channel_behind_s:.1f} sim s behind now")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"RSS start {st.rss_start_mib:.0f} MiB, end {st.rss_end_mib:.0f} MiB, "
          f"peak {peak:.0f} MiB")
    for mode, q in rec.squitters.items():
        print(f"squitters {mode}: {q.decoded} of {q.heard} decoded = {q.decoded_share:.2%}")
    print(f"min separation {rec.min_separation_m:.1f} m at {rec.min_separation_at}; "
          f"{len(rec.conflicts)} conflicts (< {rec.margin_m:g} m); avoidance "
          f"{args.avoidance}: {sum(u.avoidance_manoeuvres for u in rec.uavs)} manoeuvres")
    if args.out is not None:
        from dataclasses import asdict

        print("report ->", write_outputs(args.out, [rec], {**asdict(opts), "stats": [st],
                                                            "plan_counts_max":
                                                                [run.plan_counts_max],
                                                            "events": [run.events]},
                                                   run.scn.airspace))
    landed = sum(1 for u in rec.uavs if u.landed_s is not None)
    print(f"landed {landed}/{args.uavs}, failed {st.failed}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
