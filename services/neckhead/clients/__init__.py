"""Clients of the neckhead services, for other services and users (numpy + httpx; no service internals)."""

from neckhead.clients.inference import InferenceClient, InferenceError

__all__ = ["InferenceClient", "InferenceError"]
