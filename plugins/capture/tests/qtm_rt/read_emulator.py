"""Drive the bipmirror QTM emulator with the official Qualisys Python SDK (PyPI `qtm-rt`).

Usage: python3 read_emulator.py PORT FRAMES
Connects to 127.0.0.1:PORT (protocol 1.25), reads the General and 3D parameters, streams
`3d` until FRAMES data packets arrived, and prints JSON:
{"version": "...", "labels": [...], "frequency": F, "up": "+Z",
 "frames": [{"frame": N, "markers": [[x, y, z] | null, ...]}, ...]} (positions in mm).
"""

import asyncio
import json
import math
import sys
import xml.etree.ElementTree as ET

import qtm_rt


async def main(port, wanted):
    conn = await qtm_rt.connect("127.0.0.1", port=port, version="1.25", timeout=5)
    if conn is None:
        raise RuntimeError(f"qtm_rt.connect to port {port} failed")
    version = (await conn.qtm_version()).decode()
    root = ET.fromstring(await conn.get_parameters(parameters=["general", "3d"]))
    labels = [label.find("Name").text for label in root.iter("Label")]
    frequency = float(root.find("General/Frequency").text)
    up = root.find("The_3D/AxisUpwards").text
    frames = []
    done = asyncio.get_running_loop().create_future()

    def on_packet(packet):
        _, markers = packet.get_3d_markers()
        frames.append(
            {
                "frame": packet.framenumber,
                "markers": [
                    None if math.isnan(m.x) else [m.x, m.y, m.z] for m in markers
                ],
            }
        )
        if len(frames) >= wanted and not done.done():
            done.set_result(None)

    await conn.stream_frames(components=["3d"], on_packet=on_packet)
    await asyncio.wait_for(done, 20)
    await conn.stream_frames_stop()
    conn.disconnect()
    out = {"version": version, "labels": labels, "frequency": frequency, "up": up}
    out["frames"] = frames
    print(json.dumps(out))


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1]), int(sys.argv[2])))
