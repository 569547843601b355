"""Writes the hand-made seeds of the four parser fuzz targets into
corpus/<target>/seed-* (see docs/reliability.md). Run from fuzz/, with the
RotorContact model description as the first argument:

    cargo run --release -p cosim-harness --bin rotorsim -- pack-fmu --out /tmp/RC.fmu
    unzip -p /tmp/RC.fmu modelDescription.xml > /tmp/rc-md.xml
    python3 make_parser_seeds.py /tmp/rc-md.xml
"""

import io
import os
import re
import sys
import zipfile

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
md_full = open(sys.argv[1], encoding="utf-8").read()


def write(target, name, data, prefix="seed-"):
    d = os.path.join("corpus", target)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode("utf-8")
    with open(os.path.join(d, prefix + name), "wb") as f:
        f.write(data)


# --- scenario TOML: the shipped scenarios and variations.
scen = os.path.join(ROOT, "cosim-harness", "scenarios")
for f in sorted(os.listdir(scen)):
    if f.endswith(".toml"):
        write("scenario_toml", f[:-5], open(os.path.join(scen, f), encoding="utf-8").read())
write("scenario_toml", "minimal", '[experiment]\nstop_time = 1.0\n[[fmu]]\nname = "rotor"\nfile = "builtin:RotorContact"\n')
write("scenario_toml", "jacobi-record", '''[experiment]
start_time = 0.5
stop_time = 0.75
step = 3e-4
algorithm = "jacobi"
[[fmu]]
name = "a"
file = "other.fmu"
parameters = { k_s = 2.0, ext_node = 5, slip_velocity_literal = true }
start = { F_ext_y = 1.5 }
logging = true
[[connection]]
from = "a.y5"
to = "a.F_ext_y"
[[estimator]]
name = "e"
kind = "stabilised"
rotor = "a"
noise_std = 0.0
seed = 18446744073709551615
settings = { substeps = 4, nis_gate_probability = 0.0 }
[record]
variables = ["a.y5", "a.contact"]
measurements = true
[analysis]
rotor = "a"
plots = false
''')
# F6 (docs/reliability.md): a step the times cannot resolve.
write("scenario_toml", "unresolvable-step", "[experiment]\nstart_time = 1e10\nstop_time = 1.0000000001e10\nstep = 1e-6\n[[fmu]]\nname = \"r\"\nfile = \"builtin:RotorContact\"\n", prefix="regression-")
write("scenario_toml", "nan-step", "[experiment]\nstop_time = 1.0\nstep = nan\n")

# --- measurement CSV.
rows = "".join(f"{k * 1e-3!r},{1e-5 * k:.6e},{-2e-5 * k:.6e},3.5e-6,-0.0\n" for k in range(1, 9))
write("measurement_csv", "plain", "time,y2,x2,y8,x8\n" + rows)
write("measurement_csv", "reordered-comments-gap", "# recorded\n\n x8 , time,y8,x2,y2\n0,0.001,0,0,0\n# gap\n1e-7,0.004,2,3,4\n")
write("measurement_csv", "bad-time", "time,y2,x2,y8,x8\n0.002,0,0,0,0\n0.001,0,0,0,0\n")
write("measurement_csv", "nan", "time,y2,x2,y8,x8\n0.001,NaN,0,0,0\n")
write("measurement_csv", "short-row", "time,y2,x2,y8,x8\n0.001,0,0\n")

# --- modelDescription.xml: the RotorContact one, a trimmed one, a
# pythonfmu-like one, Model Exchange only.
md_small = re.sub(r"<ModelVariables>.*</ModelStructure>", """<ModelVariables>
    <ScalarVariable name="k_s" valueReference="1" causality="parameter" variability="tunable">
      <Real start="1"/>
    </ScalarVariable>
    <ScalarVariable name="F_ext_y" valueReference="23" causality="input" variability="continuous">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="y2" valueReference="25" causality="output" variability="continuous" initial="calculated">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="contact" valueReference="37" causality="output" variability="discrete">
      <Boolean/>
    </ScalarVariable>
    <ScalarVariable name="ext_node" valueReference="18" causality="parameter" variability="fixed">
      <Integer start="5"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3"/>
      <Unknown index="4"/>
    </Outputs>
  </ModelStructure>""", md_full, flags=re.S)
md_small = re.sub(r"<UnitDefinitions>.*</UnitDefinitions>", "", md_small, flags=re.S)
assert md_small != md_full
write("model_description", "rotorcontact", md_full)
write("model_description", "small", md_small)
md_py = md_small.replace('generationTool="fmu-export 0.1.0"', 'generationTool="PythonFMU 0.7.0"').replace(
    'modelIdentifier="RotorContact"', 'modelIdentifier="PDController"')
write("model_description", "pythonfmu-like", md_py)
write("model_description", "model-exchange-only", md_small.replace("<CoSimulation", "<ModelExchange"))
write("model_description", "enumeration", md_small.replace(
    "<ModelVariables>", '<TypeDefinitions><SimpleType name="E"><Enumeration><Item name="a" value="1"/></Enumeration></SimpleType></TypeDefinitions>\n  <ModelVariables>'))


# --- FMU zip: stored (so that the fuzzer can mutate the XML in place) and
# deflated, with a stand-in binary (never loaded: Fmu::load does not dlopen).
def fmu(md, entries=(), method=zipfile.ZIP_STORED, identifier="RotorContact"):
    b = io.BytesIO()
    with zipfile.ZipFile(b, "w", method) as z:
        z.writestr("modelDescription.xml", md)
        z.writestr(f"binaries/linux64/{identifier}.so", b"\x7fELF not a library")
        for name, data in entries:
            z.writestr(name, data)
    return b.getvalue()


write("fmu_zip", "small-stored", fmu(md_small))
write("fmu_zip", "small-deflated", fmu(md_small, method=zipfile.ZIP_DEFLATED))
write("fmu_zip", "rotorcontact-deflated", fmu(md_full, [("documentation/index.html", "<html></html>")], zipfile.ZIP_DEFLATED))
write("fmu_zip", "no-binary", fmu(md_small, identifier="Other"))
write("fmu_zip", "traversal", fmu(md_small, [("../../escape.txt", "x"), ("resources/a/../../b", "y")]))
write("fmu_zip", "not-cosim", fmu(md_small.replace("<CoSimulation", "<ModelExchange")))
