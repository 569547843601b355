#!/usr/bin/env python3
"""Writes the hand-made seed inputs of the `capi` fuzz target into
corpus/capi/ (file names seed-*). Each seed is a readable call sequence in the
byte format of fmu-export/tests/fuzz_driver/mod.rs; libFuzzer grows the
corpus from them, `cargo fuzz cmin` keeps what adds coverage.

    python3 make_seeds.py
"""
import hashlib
import pathlib

# ops (opcode byte, then its argument bytes), see Driver::op
INST = [0, 5, 0, 3, 5, 2, 0, 0]          # instantiate "fuzzN", CS, right GUID, file:///, logger
INST_LOG = [0, 5, 0, 3, 5, 2, 0, 1]      # ... with loggingOn
INST_MEM = [0, 5, 0, 3, 0, 6, 0, 0]      # ... NULL resources, memory callbacks given
INIT = [29, 0, 0]                        # setup(0, no stop), enter, exit on live[0]
INIT_STOP = [29, 0, 1]                   # ... stop time 0.01
def step(h=17, comp=0):                  # DoStep(time, h); h: index into REALS (17 = 1e-3)
    return [23, comp, 0, h, 0, 0]
def set_real(vr, val, comp=0):           # SetReal(one vr, one value from REALS)
    return [12, comp, 1, 0, vr, val, 0]
GET_OUT = [8, 0, 5, 0, 25, 29, 33, 36, 40, 0]   # GetReal y2, y5, d5, F_N, phi_whirl
GET_STATE = [16, 0, 0]
SET_STATE = [17, 0, 0]
SERIALIZE = [20, 0, 0, 0]
DESER_OWN = [21, 0, 0, 0, 0, 0]
def deser_forged(*edits):                # re-framed own payload, bytes overwritten, restored
    ops = [21, 0, 2, 0, len(edits) - 1]
    for at, byte in edits:
        ops += [at & 0xFF, at >> 8, 1, byte]
    return ops + [0, 0, 0]
TERMINATE = [6, 0]
RESET = [7, 0]
FREE = [1, 0]

SEEDS = {
    "lifecycle": INST + INIT + step() + step() + GET_OUT + TERMINATE + RESET + INIT + step() + FREE,
    "state-round-trip": INST + INIT + step() + GET_STATE + step() + SET_STATE + SERIALIZE + DESER_OWN
    + SET_STATE + step() + FREE,
    "forged-state": INST + INIT + step() + GET_STATE + SERIALIZE + deser_forged((0, 3)) + step(),
    # payload after the time (353): the model Some (1), k (1), 73 coordinates (1), the 72 modal coordinates
    # z of LinearMethod::Modal (the default) from 357, then MODAL_TAG at 933. 0x7F in the top byte of z_1
    # (372) or z_13 (468) makes the outputs of the next step overflow: fmi2Discard. (Before Modal was the
    # default this seed wrote 500, the top byte of the 18th plane-permuted coordinate; in modal coordinates
    # that one is a mode the outputs stay finite with.)
    "forged-model": INST + INIT + step() + GET_STATE + SERIALIZE + deser_forged((372, 0x7F)) + step(),
    # four top bytes at once (z_1, z_13, z_22, z_40), so that a new grouping of block_diagonalize that
    # moves the modes still leaves one the outputs see
    "forged-mode": INST + INIT + step() + GET_STATE + SERIALIZE
    + deser_forged((372, 0x7F), (468, 0x7F), (540, 0x7F), (684, 0x7F)) + step(),
    # payload: lifecycle (1), 41 values (335), start_time (8), stop_time None (1), time (8): the
    # top bytes of time are at 351 and 352
    "forged-time": INST + INIT + step() + GET_STATE + SERIALIZE + deser_forged((351, 0xF8), (352, 0x7F)) + step(),
    "tunable": INST_LOG + INIT_STOP + set_real(2, 22) + step() + set_real(23, 25) + step(14) + set_real(1, 0)
    + step(),
    "discard": INST + INIT + set_real(1, 13) + step() + step() + step(),
    "tiny-internal-step": INST + set_real(17, 12) + INIT + step(),
    "huge-step": INST + INIT + step(33) + step(7),
    "bad-args": INST_MEM + [3, 0, 1, 4, 5, 1, 4] + INIT + step(4) + step(0) + step(31) + [8, 0, 3, 6, 240, 0, 0]
    + [2, 0, 1, 3, 0, 10, 13, 6] + [11, 0, 1, 0, 0, 0],
    "two-instances": INST + INST + INIT + [29, 1, 0] + step(17, 1) + step(17, 0) + [17, 1, 0] + [1, 1] + step(),
}

out = pathlib.Path(__file__).parent / "corpus" / "capi"
out.mkdir(parents=True, exist_ok=True)
for name, ops in SEEDS.items():
    data = bytes(ops)
    (out / f"seed-{name}").write_bytes(data)
    print(f"seed-{name}: {len(data)} bytes, sha1 {hashlib.sha1(data).hexdigest()[:12]}")
