"""What recording costs: stepping speed of a scene with and without the rerun recorder.

    python benchmarks/recording.py [--scene surf] [--duration 1.0] [--repeats 2]
                                   [--set KEY=VALUE ...] [--json FILE]

Each repeat runs the scene for ``--duration`` simulated seconds (after its relaxation, which is
timed too) twice, without and with the recorder, alternating so that the machine's drift hits
both alike; the fastest of each is reported, with the recording's size per simulated second.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from surfview.record.recorder import RerunRecorder
from surfview.scene.loader import load_scene
from surfview.simulation.loop import run
from surfview.simulation.simulation import Simulation


def once(scene: str, overrides: list[str], duration: float, record: bool) -> dict:
    config = load_scene(scene, [*overrides, f"run.duration={duration}"])
    sim = Simulation(config)
    observers = []
    size = 0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.rrd"
        if record:
            observers.append(RerunRecorder(path))
        result = run(sim, duration, observers)
        if record:
            size = path.stat().st_size
    simulated = result.sim_time - sim.start_time
    return {"particle_steps_per_s": result.particle_steps_per_s,
            "wall_time_s": result.stepping_wall_time_s, "simulated_s": simulated,
            "bytes": size, "bytes_per_simulated_s": size / simulated if simulated else 0.0,
            "status": result.status}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="surf")
    parser.add_argument("--duration", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args()
    once(args.scene, args.overrides, 0.01, True)  # compile everything once
    best = {False: None, True: None}
    for _ in range(args.repeats):
        for record in (False, True):
            r = once(args.scene, args.overrides, args.duration, record)
            rate = r["particle_steps_per_s"]
            if best[record] is None or rate > best[record]["particle_steps_per_s"]:
                best[record] = r
    off, on = best[False], best[True]
    cost = 1.0 - on["particle_steps_per_s"] / off["particle_steps_per_s"]
    print(f"scene {args.scene}, {args.duration:g} s after the relaxation, best of {args.repeats}")
    print(f"  without recording {off['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s")
    print(f"  with recording    {on['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s "
          f"({100 * cost:+.1f} % cost), {on['bytes_per_simulated_s'] / 1e6:.1f} MB per "
          f"simulated second")
    if args.json:
        Path(args.json).write_text(json.dumps({"without": off, "with": on, "cost": cost}, indent=2))


if __name__ == "__main__":
    main()
