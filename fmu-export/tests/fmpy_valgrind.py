"""RotorContact.fmu in FMPy 0.3.32 under valgrind memcheck (docs/reliability.md).

    python fmpy_valgrind.py run <RotorContact.fmu> <cycles>     # the host (under valgrind or not)
    python fmpy_valgrind.py report <valgrind.xml>               # the verdict on valgrind's XML

`run` drives the FMU the way FMPy users do: simulate_fmu (20 ms, 1 ms output interval), then
FMPy's FMU2Slave by hand: initialisation, steps, get/set/serialise/deserialise FMU state,
terminate, free, and `cycles` instantiate/free cycles. FMPy's freeInstance also unloads the
library (dlclose), so every cycle is a new FMU2Slave: load, instantiate, free, unload. It prints
the resident set size after a tenth of the cycles and after all of them (natively, a leak of
the FMU per load shows there: 13 kB a cycle before the fix of docs/reliability.md).

`report` reads valgrind's XML and keeps only the errors with a frame in RotorContact.so:
CPython, numpy and lxml have their own valgrind noise (and PYTHONMALLOC=malloc is needed for
valgrind to see Python's allocations at all), so the verdict is about the FMU's frames only.
Exit status 1 if there is any such error or leak.
"""

import os
import sys
import xml.etree.ElementTree as ET


def rss_kb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024


def run(fmu, cycles):
    from fmpy import extract, read_model_description, simulate_fmu
    from fmpy.fmi2 import FMU2Slave

    result = simulate_fmu(fmu, stop_time=0.02, output_interval=1e-3, start_values={"mu": 0.3})
    assert len(result) == 21 and result["time"][-1] == 0.02, result["time"]

    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = extract(fmu)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="valgrind")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr["mu"]], [0.3])
    slave.exitInitializationMode()
    t = 0.0
    for _ in range(10):
        slave.doStep(t, 1e-3)
        t += 1e-3
    outputs = [vr[n] for n in ("y2", "x2", "y8", "x8", "d5", "Fc_y", "Fc_x", "phi_whirl")]
    state = slave.getFMUstate()
    for _ in range(10):
        slave.doStep(t, 1e-3)
        t += 1e-3
    a = slave.getReal(outputs)
    blob = slave.serializeFMUstate(state)
    slave.freeFMUstate(state)
    restored = slave.deSerializeFMUstate(blob)
    slave.setFMUstate(restored)
    t = 0.01
    for _ in range(10):
        slave.doStep(t, 1e-3)
        t += 1e-3
    b = slave.getReal(outputs)
    assert a == b, (a, b)
    slave.freeFMUstate(restored)
    slave.terminate()
    slave.freeInstance()
    rss = {}
    for i in range(cycles):
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"cycle{i}")
        slave.instantiate()
        slave.freeInstance()
        if i + 1 in (cycles // 10, cycles):
            rss[i + 1] = rss_kb()
    print(f"fmpy host: ok, simulate_fmu + lifecycle + state round trip + {cycles} cycles")
    print("fmpy host: rss " + ", ".join(f"after {n} cycles {kb} kB" for n, kb in rss.items()))


def report(xml_file):
    ours = {}
    total = 0
    for error in ET.parse(xml_file).getroot().iter("error"):
        total += 1
        objs = [f.findtext("obj") or "" for f in error.iter("frame")]
        if any(o.endswith("RotorContact.so") for o in objs):
            kind = error.findtext("kind")
            what = error.findtext("xwhat/text") or error.findtext("what") or ""
            leaked = int(error.findtext("xwhat/leakedbytes") or 0)
            ours.setdefault(kind, []).append((what, leaked))
    print(f"valgrind: {total} errors and leak records in all, {sum(map(len, ours.values()))} "
          f"with a frame in RotorContact.so")
    for kind, items in sorted(ours.items()):
        print(f"  {kind}: {len(items)} records, {sum(n for _, n in items)} bytes")
        for what, _ in items[:3]:
            print(f"    {what}")
    return 1 if ours else 0


if __name__ == "__main__":
    if sys.argv[1] == "run":
        run(sys.argv[2], int(sys.argv[3]))
    else:
        sys.exit(report(sys.argv[2]))
