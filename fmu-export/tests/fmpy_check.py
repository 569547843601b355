"""Cross-checks of RotorContact.fmu with FMPy 0.3.32.

Run by tests/fmpy_crosscheck.rs (which packs the FMU and compares the CSV
files written here with rotor-model run directly):

    .venv/bin/python fmu-export/tests/fmpy_check.py RotorContact.fmu OUTDIR

Writes to OUTDIR, each with a header `time,<outputs...>` and every value as
Python's repr (shortest digits that parse back to the same double):
  fmpy_1ms.csv        simulate_fmu, 0..5 s, output interval 1 ms (forward whirl)
  fmpy_100ms.csv      simulate_fmu, 0..5 s, output interval 0.1 s: FMPy's steps
                      of 0.1000000000000003 s and similar
  container_1ms.csv   the same 1 ms run of FMPy's container_fmu wrapping the FMU
"""

import copy
import pathlib
import shutil
import sys

import fmpy
from fmpy import read_model_description, simulate_fmu
from fmpy.container_fmu.config import Component, Configuration
from fmpy.container_fmu.cli import create_container_fmu
from fmpy.model_description import Unknown


def write_csv(result, names, path):
    with open(path, "w", encoding="utf-8") as f:
        f.write(",".join(["time"] + names) + "\n")
        for row in result:
            f.write(",".join(repr(float(row[n])) for n in ["time"] + names) + "\n")


def output_names(md):
    return [v.name for v in md.modelVariables if v.causality == "output"]


def container(fmu, workdir):
    """FMPy's container_fmu holding the rotor FMU, exposing all its outputs."""
    md = read_model_description(fmu)
    component = Component(name="rotor", filename=pathlib.Path(fmu), modelDescription=md)
    cmd = copy.deepcopy(md)
    cmd.modelName = "RotorContainer"
    cmd.guid = "{5a1e0000-0000-4000-8000-c0a7a1e00001}"
    cmd.description = "FMPy container_fmu wrapping RotorContact"
    cmd.coSimulation.canGetAndSetFMUstate = False
    cmd.coSimulation.canSerializeFMUstate = False
    # The container steps its components with this fixed step (its JSON requires one).
    cmd.coSimulation.fixedInternalStepSize = 1e-3
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    # The container reserves value reference 0 for the independent variable
    # and maps its value reference k to entry k - 1 of its variable list, so
    # `time` must come first and stay unmapped.
    time = next(v for v in md.modelVariables if v.causality == "independent")
    cmd.modelVariables = [copy.deepcopy(time)] + [copy.deepcopy(v) for v in outputs]
    cmd.outputs = [Unknown(index=i + 2, variable=v) for i, v in enumerate(cmd.modelVariables[1:])]
    cmd.initialUnknowns = [Unknown(index=i + 2, variable=v) for i, v in enumerate(cmd.modelVariables[1:])]
    mappings = {cv: [(component, v)] for cv, v in zip(cmd.modelVariables[1:], outputs)}
    config = Configuration(
        parallelDoStep=False,
        modelDescription=cmd,
        components=[component],
        connections=[],
        variableMappings=mappings,
    )
    unzipdir = pathlib.Path(workdir) / "container_unzipped"
    unzipdir.mkdir(parents=True, exist_ok=True)
    filename = pathlib.Path(workdir) / "RotorContainer.fmu"
    if filename.exists():
        filename.unlink()
    create_container_fmu(config, unzipdir, filename)
    shutil.rmtree(unzipdir)
    return str(filename)


def main():
    fmu, outdir = sys.argv[1], pathlib.Path(sys.argv[2])
    outdir.mkdir(parents=True, exist_ok=True)
    assert fmpy.__version__ == "0.3.32", fmpy.__version__
    md = read_model_description(fmu, validate=True)
    names = output_names(md)

    result = simulate_fmu(fmu, start_time=0.0, stop_time=5.0, output_interval=1e-3, output=names)
    write_csv(result, names, outdir / "fmpy_1ms.csv")
    print(f"fmpy 1 ms: {len(result)} rows")

    result = simulate_fmu(fmu, start_time=0.0, stop_time=5.0, output_interval=0.1, output=names)
    write_csv(result, names, outdir / "fmpy_100ms.csv")
    print(f"fmpy 0.1 s: {len(result)} rows")

    cfmu = container(fmu, outdir)
    result = simulate_fmu(cfmu, start_time=0.0, stop_time=5.0, output_interval=1e-3, output=names)
    write_csv(result, names, outdir / "container_1ms.csv")
    print(f"container 1 ms: {len(result)} rows")


if __name__ == "__main__":
    main()
