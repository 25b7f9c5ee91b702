"""Drive the bipmirror NDI emulator with an independent CAPI host: PyPI `ndicapi` (ndicapy).

Usage: python3 read_emulator.py DEVICE
Connects like ndicapi's own tools (probe, INIT, COMM 115200, VER, PHSR/PINIT/PENA, TSTART),
then reads one BX:1000 and one TX:1801 reply and prints JSON:
{"bx": [[x, y, z], ...], "tx": [[x, y, z], ...], "ver": "..."} (positions in mm).

ndicapy's Python wrapper returns a binary reply as a NUL-terminated UTF-8 string, so a BX reply
only survives it when its body is shorter than 128 bytes (the length's high byte then ends the
string): BX:1000 with at most 9 strays. The C parser underneath reads the whole reply.
"""

import json
import sys

import ndicapy


def check(dev, what):
    err = ndicapy.ndiGetError(dev)
    if err != ndicapy.NDI_OKAY:
        raise RuntimeError(f"{what}: {ndicapy.ndiErrorString(err)} (0x{err:04x})")


def main(path):
    if ndicapy.ndiProbe(path) != ndicapy.NDI_OKAY:
        raise RuntimeError(f"ndiProbe({path}) failed")
    dev = ndicapy.ndiOpen(path)
    if not dev:
        raise RuntimeError(f"ndiOpen({path}) failed")
    reply = ndicapy.ndiCommand(dev, "INIT:")
    check(dev, "INIT")
    reply = ndicapy.ndiCommand(dev, "COMM:50000")
    check(dev, f"COMM ({reply})")
    ver = ndicapy.ndiCommand(dev, "VER:4")
    check(dev, "VER")
    for which in ("02", "03"):
        ndicapy.ndiCommand(dev, f"PHSR:{which}")
        check(dev, "PHSR")
        for i in range(ndicapy.ndiGetPHSRNumberOfHandles(dev)):
            handle = ndicapy.ndiGetPHSRHandle(dev, i)
            ndicapy.ndiCommand(dev, f"PINIT:{handle:02X}" if which == "02" else f"PENA:{handle:02X}D")
            check(dev, "PINIT/PENA")
    ndicapy.ndiCommand(dev, "TSTART:")
    check(dev, "TSTART")
    ndicapy.ndiCommand(dev, "BX:1000")
    check(dev, "BX")
    n = ndicapy.ndiGetBXNumberOfPassiveStrays(dev)
    bx = [list(ndicapy.ndiGetBXPassiveStray(dev, i)) for i in range(n)]
    ndicapy.ndiCommand(dev, "TX:1801")
    check(dev, "TX")
    n = ndicapy.ndiGetTXNumberOfPassiveStrays(dev)
    tx = [list(ndicapy.ndiGetTXPassiveStray(dev, i)) for i in range(n)]
    ndicapy.ndiCommand(dev, "TSTOP:")
    check(dev, "TSTOP")
    ndicapy.ndiClose(dev)
    print(json.dumps({"bx": bx, "tx": tx, "ver": ver}))


if __name__ == "__main__":
    main(sys.argv[1])
