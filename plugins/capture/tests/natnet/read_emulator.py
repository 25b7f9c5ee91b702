"""Drive the bipmirror NatNet emulator with an independent client: PyPI `natnet` (0.3.x).

Usage: python3 read_emulator.py PORT FRAMES
Connects in unicast to 127.0.0.1:PORT, requests the data descriptions, collects FRAMES frames
and prints JSON: {"app": "...", "version": "M.m", "sets": {name: [labels]},
 "frames": [{"frame": N, "sets": {name: [[x, y, z] | null, ...]},
             "occluded": [[model, marker], ...]}, ...]} (positions in metres).
"""

import json
import math
import sys
import time

from natnet import NatNetClient


def main(port, wanted):
    client = NatNetClient(
        server_ip_address="127.0.0.1",
        local_ip_address="127.0.0.1",
        command_port=port,
        use_multicast=False,
    )
    frames, descriptions = [], []
    client.on_data_frame_received_event.handlers.append(frames.append)
    client.on_data_description_received_event.handlers.append(descriptions.append)
    client.connect(5)
    info = client.server_info
    client.request_modeldef()
    client.run_async()
    deadline = time.time() + 20
    while (len(frames) < wanted or not descriptions) and time.time() < deadline:
        time.sleep(0.05)
    client.shutdown()
    if not descriptions or len(frames) < wanted:
        raise RuntimeError(f"got {len(frames)} frames, {len(descriptions)} descriptions")
    out = {
        "app": info.application_name,
        "version": str(info.nat_net_protocol_version.truncate(2)),
        "sets": {s.name: list(s.marker_names) for s in descriptions[0].marker_sets},
        "frames": [
            {
                "frame": f.prefix.frame_number,
                "sets": {
                    s.model_name: [
                        None if math.isnan(p[0]) else list(p) for p in s.marker_pos_list
                    ]
                    for s in f.marker_sets
                },
                "occluded": [
                    [m.model_id, m.marker_id] for m in f.labeled_markers if m.occluded
                ],
            }
            for f in frames
        ],
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]))
