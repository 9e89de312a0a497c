"""``roughgas scenes``: list the packaged scenes, or print one as TOML to copy and edit."""

from __future__ import annotations

import sys

HELP = """List the scenes shipped with roughgas (one line each: N, area fraction phi, r_n, r_t^m, mu,
xi0, duration), or print one as TOML (`roughgas scenes NAME > my.toml`) to edit and run with
`roughgas simulate my.toml --out DIR [--engine soft|dsmc|ed]`. [numerics] keys: contact_time,
steps_per_contact, skin, neighbor_capacity, stepping (soft), chunk_time, checkpoint_interval,
dtype (all), ed_tc (TC-model time in mean free times) and ed_kicks (kicks per disc per mean free
time) for the event-driven engine."""


def register(sub) -> None:
    p = sub.add_parser("scenes", help="list the packaged scenes or print one as TOML", description=HELP)
    p.add_argument("name", nargs="?", help="a packaged scene name or a scene .toml file: print it as TOML")
    p.set_defaults(func=run)


def summary(scene) -> str:
    """One line with a scene's key parameters."""
    p, c, pr = scene.particles, scene.collision, scene.protocol
    return (f"N={p.N:<6d} phi={p.area_fraction:<5g} r_n={c.normal_restitution:<5g} "
            f"r_t^m={c.max_tangential_restitution:<5g} mu={c.friction:<4g} xi0={scene.driving.xi0:g} "
            f"duration={pr.duration:g}")


def run(args) -> int:
    from ..scenes import list_scenes, load_scene

    if args.name:
        sys.stdout.write(load_scene(args.name).to_toml())
        return 0
    names = list_scenes()
    width = max(len(n) for n in names)
    for name in names:
        print(f"{name:<{width}}  {summary(load_scene(name))}")
    return 0
