"""A minimal Python client of the simulation service: create a session, read the scene and 10 frames, move the doll.

    python scripts/sim_client_example.py --url http://127.0.0.1:8100 [--token TOKEN]

Needs httpx, websockets and the generated protobuf code (neckhead.simulation.wire.sim_pb2), all in the sim extra.
"""

from __future__ import annotations

import argparse

import httpx
from websockets.sync.client import connect

from neckhead.simulation.wire import sim_pb2 as pb


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--url", default="http://127.0.0.1:8100")
    parser.add_argument("--token", default=None)
    args = parser.parse_args()
    headers = {"Authorization": f"Bearer {args.token}"} if args.token else {}
    session = (
        httpx.post(f"{args.url}/v1/sessions", json={"controller": "oracle"}, headers=headers, timeout=60)
        .raise_for_status()
        .json()
    )
    ws_url = args.url.replace("http", "ws", 1) + session["stream"]
    with connect(ws_url, additional_headers=headers, max_size=None) as ws:
        # The stream is binary protobuf; decode=False makes recv() return bytes (never str) for FromString.
        scene = pb.ServerMessage.FromString(ws.recv(decode=False)).scene  # the first message is always the Scene
        print(f"scene: {scene.model_name}, {len(scene.bodies)} bodies, {len(scene.muscles)} muscles")
        frames: list[pb.Frame] = []
        while len(frames) < 10:
            msg = pb.ServerMessage.FromString(ws.recv(decode=False))
            if msg.WhichOneof("kind") == "frame":
                frames.append(msg.frame)
        print(
            f"10 frames, t = {frames[0].sim_time_s:.2f} .. {frames[-1].sim_time_s:.2f} s, head error "
            f"{frames[-1].head_error_deg:.2f} deg, controller {frames[-1].controller.active}"
        )
        ws.send(pb.ClientMessage(seq=1, move_target=pb.MoveTarget(position_m=[1.0, 0.4, 0.3])).SerializeToString())
        while True:
            msg = pb.ServerMessage.FromString(ws.recv(decode=False))
            if msg.WhichOneof("kind") == "error":
                print(f"refused: {msg.error.field}: {msg.error.message}")
                return 1
            if msg.WhichOneof("kind") == "frame" and msg.frame.last_command_seq >= 1:
                print(f"target moved to {list(msg.frame.target_m)} at t = {msg.frame.sim_time_s:.2f} s")
                break
    httpx.delete(f"{args.url}/v1/sessions/{session['id']}", headers=headers)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
