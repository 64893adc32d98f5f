"""Regenerate the shipped tracks in ``assets/tracks/`` from their seeds.

    python -m regq_envs.racing.make_tracks [--out assets/tracks]

Each shipped track is a ``Track.procedural`` draw saved as a ``regq-track/1`` file (control
points every 10 m); the seeds and parameters below are the whole recipe.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from regq_envs.racing.track import Track

SHIPPED = {
    # name: (seed, length_m, n_corners, roughness, description)
    "default": (11, 4900.0, 22, 0.5,
                "the default track: 4.9 km, 22 bends; the bot laps in about 144 s from a standing "
                "start"),
    "technical": (20, 3500.0, 26, 0.55, "3.5 km of tight bends (26 control corners)"),
    "flowing": (3, 5000.0, 14, 0.35, "5 km of long, fast bends (14 control corners)"),
}


def make(out: Path) -> list[Path]:
    """Write every shipped track into ``out``; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, (seed, length, corners, rough, text) in SHIPPED.items():
        track = Track.procedural(seed, length_m=length, n_corners=corners, roughness=rough,
                                 name=name)
        track.description = f"{text}. Made by {track.description}."
        path = out / f"{name}.json"
        track.save(path, step=5)
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("assets/tracks"))
    args = parser.parse_args(argv)
    for path in make(args.out):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
