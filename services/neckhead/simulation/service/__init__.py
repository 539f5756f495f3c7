"""The simulation service: closed-loop sessions streamed to browsers as protobuf over WebSockets (issue 12).

session.py (framework-free core) <- runner.py (process/thread) <- server.py (FastAPI edge); stream.py encodes.
"""
