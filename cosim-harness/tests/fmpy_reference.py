"""FMPy 0.3.32 reference runs for the cosim-harness integration tests.

Run by tests/*.rs with the pinned venv (.venv/bin/python, made by
scripts/setup.sh); every CSV has the header `time,<outputs...>` and every
value as Python's repr (shortest digits that parse back to the same double).

    python fmpy_reference.py simulate FMU OUT.csv STOP STEP [NAME=VALUE ...]
        fmpy.simulate_fmu(FMU, 0..STOP, output_interval=STEP, start_values),
        every output of the FMU.
    python fmpy_reference.py container-rotor ROTOR.fmu OUT.fmu
        FMPy's container_fmu holding the rotor FMU, exposing all its outputs.
    python fmpy_reference.py container-coupled ROTOR.fmu CONTROLLER.fmu OUT.fmu
        FMPy's container_fmu holding the rotor and the PD controller, with
        rotor.{y5,x5,vy5,vx5} -> controller.{y,x,vy,vx} and
        controller.{F_y,F_x} -> rotor.{F_ext_y,F_ext_x}, exposing the rotor's
        outputs and the controller's F_y, F_x.
"""

import copy
import ctypes
import os
import pathlib
import shutil
import sys
import tempfile

import fmpy
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.container_fmu.cli import create_container_fmu
from fmpy.container_fmu.config import Component, Configuration, Connection
from fmpy.model_description import Unknown


def write_csv(result, names, path):
    with open(path, "w", encoding="utf-8") as f:
        f.write(",".join(["time"] + names) + "\n")
        for row in result:
            f.write(",".join(repr(float(row[n])) for n in ["time"] + names) + "\n")


def outputs(md):
    return [v for v in md.modelVariables if v.causality == "output"]


def parse_value(text):
    if text in ("true", "false"):
        return text == "true"
    try:
        return int(text)
    except ValueError:
        return float(text)


def release_pythonfmu_state(unzipdir):
    """Works around a use-after-free at process exit in pythonfmu 0.7.0's
    binary (PythonFMU's PySlaveInstance.cpp): the global
    `std::shared_ptr<PyState> pyState` is destroyed by its `__cxa_atexit`
    handler, and afterwards `_dl_fini` runs the library's
    `__attribute__((destructor)) onLibraryUnload`, whose
    `finalizePythonInterpreter()` assigns `pyState = nullptr` on the dead
    shared_ptr: an atomic decrement of the freed 128-byte control block
    (valgrind: "Invalid read of size 4 ... in finalizePythonInterpreter ...
    8 bytes inside a block of size 128 free'd"). Offset 8 of a free chunk is
    the malloc bin's `bk` pointer (or tcache key), so now and then glibc
    aborts with "corrupted double-linked list" after the result is written.
    The library is never really unloaded (its STB_GNU_UNIQUE symbols make it
    NODELETE), so both handlers always run at exit. Calling the exported
    `finalizePythonInterpreter()` here, while `pyState` is alive and no
    instance is left, releases it properly; both exit handlers then see a
    null pointer and do nothing. Every pythonfmu binary under `unzipdir`
    (a container FMU holds its components under resources/) that is loaded
    is released; others are not loaded (RTLD_NOLOAD)."""
    for lib in sorted(pathlib.Path(unzipdir).rglob("binaries/linux64/*.so")):
        try:
            handle = ctypes.CDLL(str(lib), mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        except OSError:
            continue  # not loaded (or not loadable): nothing to release
        release = getattr(handle, "finalizePythonInterpreter", None)
        if release is not None:
            release.restype = None
            release.argtypes = []
            release()


def simulate(fmu, out, stop, step, assignments):
    md = read_model_description(fmu)
    names = [v.name for v in outputs(md)]
    start_values = {}
    for a in assignments:
        k, v = a.split("=", 1)
        start_values[k] = parse_value(v)
    # Unzipped here, not by simulate_fmu, so that the libraries' paths still
    # exist for release_pythonfmu_state.
    with tempfile.TemporaryDirectory() as unzipdir:
        extract(fmu, unzipdir)
        result = simulate_fmu(
            unzipdir,
            start_time=0.0,
            stop_time=float(stop),
            output_interval=float(step),
            start_values=start_values,
            output=names,
            fmi_type="CoSimulation",
        )
        release_pythonfmu_state(unzipdir)
    write_csv(result, names, out)
    print(f"simulate_fmu: {len(result)} rows, {len(names)} outputs")


def container(components, connections, exposed, out, name, guid):
    """components: [(name, fmu)]; connections: [(from comp, var, to comp, var)];
    exposed: [(comp, var)] become the container's outputs."""
    comps = {}
    mds = {}
    for cname, fmu in components:
        md = read_model_description(fmu)
        mds[cname] = md
        comps[cname] = Component(name=cname, filename=pathlib.Path(fmu), modelDescription=md)
    var = {c: {v.name: v for v in mds[c].modelVariables} for c in mds}
    cmd = copy.deepcopy(mds[components[0][0]])
    cmd.modelName = name
    cmd.guid = guid
    cmd.description = f"FMPy container_fmu: {name}"
    cmd.coSimulation.canGetAndSetFMUstate = False
    cmd.coSimulation.canSerializeFMUstate = False
    # The container steps its components with this fixed step (its JSON
    # requires one); the tests' communication step is the same 1 ms. FMPy
    # writes it into the FMI 2.0 description too, where it is not a legal
    # attribute: the harness's sanitiser drops it.
    cmd.coSimulation.fixedInternalStepSize = 1e-3
    cmd.defaultExperiment = None
    # The container reserves value reference 0 for the independent variable
    # and maps its value reference k to entry k - 1 of its variable list, so
    # `time` comes first and stays unmapped (as in fmu-export's check).
    time = next(v for v in mds[components[0][0]].modelVariables if v.causality == "independent")
    exposed_vars = [copy.deepcopy(var[c][v]) for c, v in exposed]
    cmd.modelVariables = [copy.deepcopy(time)] + exposed_vars
    cmd.outputs = [Unknown(index=i + 2, variable=v) for i, v in enumerate(exposed_vars)]
    cmd.initialUnknowns = [Unknown(index=i + 2, variable=v) for i, v in enumerate(exposed_vars)]
    cmd.derivatives = []
    mappings = {cv: [(comps[c], var[c][v])] for cv, (c, v) in zip(exposed_vars, exposed)}
    def connector(v):
        # FMPy 0.3.32 writes a connection's FMI 2 type ("Real") into
        # container.json, whose reader wants the FMI 3 name ("Float64"), as
        # it does for the variable mappings; only the type, value reference
        # and shape of a connector are used.
        c = copy.deepcopy(v)
        c.type = {"Real": "Float64", "Integer": "Int32"}.get(c.type, c.type)
        return c

    conns = [
        Connection(
            startElement=comps[a],
            startConnectors=[connector(var[a][av])],
            endElement=comps[b],
            endConnectors=[connector(var[b][bv])],
        )
        for a, av, b, bv in connections
    ]
    config = Configuration(
        parallelDoStep=False,
        modelDescription=cmd,
        components=[comps[c] for c, _ in components],
        connections=conns,
        variableMappings=mappings,
    )
    with tempfile.TemporaryDirectory() as tmp:
        unzipdir = pathlib.Path(tmp) / "unzipped"
        unzipdir.mkdir()
        out = pathlib.Path(out)
        if out.exists():
            out.unlink()
        create_container_fmu(config, unzipdir, out)
    print(f"container {name}: {out}")


def main():
    assert fmpy.__version__ == "0.3.32", fmpy.__version__
    cmd, args = sys.argv[1], sys.argv[2:]
    if cmd == "simulate":
        simulate(args[0], args[1], args[2], args[3], args[4:])
    elif cmd == "container-rotor":
        rotor, out = args
        md = read_model_description(rotor)
        exposed = [("rotor", v.name) for v in outputs(md)]
        container([("rotor", rotor)], [], exposed, out, "RotorContainer", "{5a1e0000-0000-4000-8000-c0a7a1e00002}")
    elif cmd == "container-coupled":
        rotor, ctrl, out = args
        md = read_model_description(rotor)
        exposed = [("rotor", v.name) for v in outputs(md)] + [("controller", "F_y"), ("controller", "F_x")]
        connections = [
            ("rotor", "y5", "controller", "y"),
            ("rotor", "x5", "controller", "x"),
            ("rotor", "vy5", "controller", "vy"),
            ("rotor", "vx5", "controller", "vx"),
            ("controller", "F_y", "rotor", "F_ext_y"),
            ("controller", "F_x", "rotor", "F_ext_x"),
        ]
        container(
            [("rotor", rotor), ("controller", ctrl)],
            connections,
            exposed,
            out,
            "RotorWithPD",
            "{5a1e0000-0000-4000-8000-c0a7a1e00003}",
        )
    else:
        sys.exit(f"unknown command {cmd}")


if __name__ == "__main__":
    main()
