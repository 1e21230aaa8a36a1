"""A service call that survives a lost response (benches and the loop harness).

A client whose request reached the server can still miss the response: seen here once in ~20 runs of
bench_controller, which then waited forever for /omx_driver/reset_statistics (a reply reader not yet matched at
the server when it answered, as we read it). Calls that are safe to repeat (a reset, a query) are sent again.
"""
from __future__ import annotations


def call_service(client, request, wait_until, attempts: int = 5, timeout_s: float = 2.0):
    """The response of `client` to `request`, sending it up to `attempts` times; `wait_until(predicate, seconds)`
    spins the client's node until predicate() or the time is up and returns predicate()."""
    for _ in range(attempts):
        future = client.call_async(request)
        if wait_until(future.done, timeout_s):
            return future.result()
        client.remove_pending_request(future)
    raise TimeoutError(f"{client.srv_name}: no response to {attempts} calls of {timeout_s:g} s each")
