"""Write the scenario files of this folder from quadeso's presets.

Run from the repository root: ``python scenarios/regenerate.py``.  The tests check that every
file here loads to the scenario its preset builds.
"""

from pathlib import Path

from quadeso.scenario_file import preset_files, write_scenario

if __name__ == "__main__":
    folder = Path(__file__).resolve().parent
    for stem, (scenario, comment) in preset_files().items():
        print(write_scenario(scenario, folder / f"{stem}.toml", comment))
