"""Print the README's speed tables from ``benchmarks/results/*.json``.

    python benchmarks/report.py
"""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def _machine(data: dict) -> str:
    steal = data.get("cpu_steal_share")
    return (f"{data['cpu_model']}, {data['cores']} cores, torch threads "
            f"{data.get('torch_threads', '-')}, python {data['python']}, torch "
            f"{data.get('torch', '-')}, gymnasium {data['gymnasium']}"
            + (f", {100 * steal:.0f}% CPU steal" if steal is not None else "")
            + f"; `{data['command']}`, {data['date']}")


def main() -> None:
    files = sorted(RESULTS.glob("*.json"))
    if not files:
        print(f"no benchmark results in {RESULTS}: run the scripts in benchmarks/ first")
        return
    for path in files:
        data = json.loads(path.read_text())
        print(f"### {path.stem}\n\n{_machine(data)}\n")
        print("| figure | value |\n|---|---:|")
        for key, value in data["figures"].items():
            shown = f"{value:,.1f}" if isinstance(value, float) else str(value)
            print(f"| {key} | {shown} |")
        print()


if __name__ == "__main__":
    main()
